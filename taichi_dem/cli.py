"""Command line: `taichi-dem run | pack | prepare | sweep | accuracy | export | plot`.

Exit status: 0 success, 2 bad input (one-line message, nothing written), 3 a stability guard
stopped the run, 1 a sweep some of whose runs failed, 130 interrupted (Ctrl-C). `run` prints
everything on stderr (Taichi's banner included); stdout carries only --json output.
"""

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path

from .engine.runtime import MAX_THREADS
from .errors import GuardTrip, SceneError, did_you_mean

# Taichi backends --arch accepts (one the machine lacks is refused: engine/runtime.py)
ARCHS = ("cpu", "gpu", "cuda", "vulkan", "metal", "opengl", "amdgpu")


class OneLineParser(argparse.ArgumentParser):
    """argparse with the project's error format: one line `error: ...`, exit 2."""

    def error(self, message):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def positive_int(text):
    """An integer >= 1 for --threads and other counts; '1e6' is read as 1000000."""
    value = count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be at least 1")
    return value


def nonnegative_int(text):
    value = count(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must not be negative")
    return value


def count(text):
    """A whole number, also written as 1e9; refused with the text quoted."""
    try:
        value = float(text) if any(c in text for c in ".eE") else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if isinstance(value, float) and (not value.is_integer()):
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    return int(value)


def threads(text):
    value = positive_int(text)
    if value > MAX_THREADS:
        raise argparse.ArgumentTypeError(f"{text!r} is more than {MAX_THREADS} threads; give 1 to {MAX_THREADS} "
                                         f"(this machine has {os.cpu_count()} cores)")
    return value


def arch(text):
    if text not in ARCHS:
        raise argparse.ArgumentTypeError(f"{text!r} is not a Taichi backend{did_you_mean(text, ARCHS)}; "
                                         f"valid: {', '.join(ARCHS)}")
    return text


def memory_size(text):
    from .scene.assembly import parse_memory_size

    try:
        return parse_memory_size(text)
    except SceneError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def apply_max_memory(args):
    """--max-memory overrides MemAvailable for this process and the runs it starts."""
    if getattr(args, "max_memory", None) is not None:
        from .scene.assembly import MEMORY_ENV

        os.environ[MEMORY_ENV] = str(args.max_memory)


@contextlib.contextmanager
def stdout_to_stderr(enabled=True, silent=False):
    """Send fd 1 to fd 2 (Taichi's banner and C++ logger write to fd 1 directly), or with `silent` to
    /dev/null; yield the real stdout."""
    if not enabled:
        yield sys.stdout
        return
    sys.stdout.flush()
    saved = os.dup(1)
    if silent:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)
    else:
        os.dup2(2, 1)
    real = os.fdopen(os.dup(saved), "w")
    try:
        yield real
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        real.flush()
        real.close()


def _out_dir(args, scene):
    if args.out:
        return Path(args.out)
    if scene.output.dir:
        return Path(scene.output.dir)
    return Path("results") / scene.stem


def _scene_for_run(args):
    from .scene import load_scene

    if args.resume:
        given = [flag for flag, value in (("SCENE", args.scene), ("--set", args.set), ("--out", args.out),
                                           ("--checkpoint-every", args.checkpoint_every),
                                           ("--overwrite", args.overwrite or None)) if value is not None]
        if given:
            raise SceneError(f"--resume {args.resume!r} continues the run in that folder with the scene and output "
                             f"settings of its checkpoint; leave out {', '.join(given)}")
        return None
    if not args.scene:
        raise SceneError("run needs a SCENE.toml (or --resume DIR)")
    overrides = list(args.set or [])
    if args.checkpoint_every is not None:
        overrides.append(f"output.checkpoint_every={args.checkpoint_every}")
    return load_scene(args.scene, overrides)


def _check_run_folder(args, out_dir):
    """Before anything runs: the folder can be written, and holds no other run's files (--overwrite
    clears them, never following links)."""
    from .io.output import check_writable_dir, clear_run_files, run_files_in

    flag = "--out" if args.out else "output folder"
    check_writable_dir(flag, out_dir)
    found = run_files_in(out_dir)
    if found and not args.overwrite:
        resumable = "checkpoint.npz" in found and "summary.json" not in found
        raise SceneError(f"{flag} {str(out_dir)!r} holds another run's files ({', '.join(found)}); give a new "
                         f"folder or pass --overwrite to clear them"
                         + (f" (or continue that run: taichi-dem run --resume {out_dir})" if resumable else ""))
    if found:
        try:
            clear_run_files(out_dir)
        except OSError as exc:
            raise SceneError(f"--overwrite cannot clear {str(out_dir)!r}: {exc.strerror or exc}") from None


def outcome_text(summary):
    """`stuck` / `rebound at V m/s`, `ejected N`, or `undecided`; None for scenes without an impact."""
    outcome = summary.get("outcome")
    if not outcome:
        return None
    if not outcome.get("decided"):
        words = "undecided"
        if outcome.get("ejected_count"):
            words += f" (ejected {outcome['ejected_count']} so far)"
        return words
    incident = outcome["incident"]
    words = "stuck" if incident["stuck"] else f"rebound at {incident['rebound_speed']:.4g} m/s"
    return f"{words}, ejected {outcome['ejected_count']}"


def final_line(summary, out_dir):
    t = summary["timings_s"]
    end = (f"decided at t = {summary['simulated_time']:.4g} s" if summary.get("stopped_early")
           else f"t = {summary['simulated_time']:.4g} s")
    outcome = outcome_text(summary)
    return (f"done: {outcome + '; ' if outcome else ''}{summary['steps']:,} steps, {end}; energy drift "
            f"{summary['energy']['drift']:.3g}; set-up and compilation {t['setup']:.3g} s, bed preparation "
            f"{t['bed']:.3g} s, stepping {t['stepping']:.3g} s, total {t['total']:.3g} s; results in {out_dir}")


def cmd_run(args):
    apply_max_memory(args)
    scene = _scene_for_run(args)
    out_dir = Path(args.resume) if scene is None else _out_dir(args, scene)
    if scene is None and out_dir.is_file():
        out_dir = out_dir.parent            # --resume DIR/checkpoint.npz
    if scene is not None:
        _check_run_folder(args, out_dir)
    quiet, verbose = args.quiet, args.verbose and not args.quiet
    # Everything but --json output goes to stderr, Taichi's banner (printed on fd 1) included.
    with stdout_to_stderr(True, silent=quiet) as out:
        info = open(os.devnull, "w") if quiet else sys.stderr
        try:
            from .run.simulation import Simulation, resume_run

            try:
                if scene is None:
                    sim, summary = resume_run(out_dir, threads=args.threads, progress=not quiet, arch=args.arch)
                else:
                    sim = Simulation(scene, threads=args.threads, progress=not quiet, arch=args.arch)
                    print(f"{sim.assembly.n} particles, effects {list(scene.simulation.effects)}, "
                          f"integrator {scene.simulation.integrator}, {scene.simulation.precision}", file=info)
                    print(f"Rayleigh time {sim.t_rayleigh:.4g} s, contact time {sim.t_contact:.4g} s, "
                          f"stable dt <= {sim.dt_max:.4g} s; dt = {sim.dt:.4g} s, end at t = "
                          f"{scene.simulation.end_time:.4g} s ({sim.n_steps:,} steps at most)", file=info)
                    summary = sim.run(out_dir)
            except KeyboardInterrupt:
                raise SceneInterrupted(_interrupt_message(out_dir)) from None
            if verbose:
                prov = summary["provenance"]
                print(f"{prov['taichi_dem']} (commit {prov['git_commit'] or 'unknown'}), Taichi {prov['taichi']}, "
                      f"NumPy {prov['numpy']}, Python {prov['python']}, {prov['threads']} threads on {prov['host']}",
                      file=info)
                n = summary["neighbours"]
                print(f"neighbour rows {n['capacity']} (grown from {n['grown_from'] or 'none'}), {n['builds']} builds, "
                      f"skin {n['skin']:.3g} m; largest overlap {summary['max_overlap_ratio']:.3g} R*; "
                      f"{summary['particle_steps_per_s'] or 0:.3g} particle-steps/s", file=info)
                print(f"wrote {', '.join(sorted(p.name for p in out_dir.iterdir() if not p.name.startswith('.')))} "
                      f"in {out_dir}", file=info)
            if not quiet:
                for warning in summary["warnings"]:
                    print(f"warning: {warning}", file=sys.stderr)
            print(final_line(summary, out_dir), file=info)
            if args.json:
                out.write(json.dumps(summary) + "\n")
        finally:
            if quiet:
                info.close()
    return 0


class SceneInterrupted(Exception):
    """Ctrl-C during a run: the message says how to resume (exit 130)."""


def _interrupt_message(out_dir):
    from .io import checkpoint

    hint = checkpoint.resume_hint(out_dir)
    if hint is not None:
        return f"interrupted; {hint}"
    return (f"interrupted; no checkpoint was written (run with --checkpoint-every STEPS to be able to resume "
            f"with taichi-dem run --resume)")


def cmd_pack(args):
    import packing

    from .io.output import check_output_file, write_output_file
    from .scene.assembly import PACK_BYTES_PER_PARTICLE, check_memory

    apply_max_memory(args)
    if args.out:
        check_output_file("--out", args.out, packing.io.BED_SUFFIXES)
    if args.plot:
        check_output_file("--plot", args.plot, (".png",))
    try:
        if args.kind == "lattice":
            check_memory(args.nx * args.ny * args.nz, f"--nx x --ny x --nz = {args.nx} x {args.ny} x {args.nz}",
                         per_particle=PACK_BYTES_PER_PARTICLE)
            bed = packing.cubic_lattice(args.nx, args.ny, args.nz, args.diameter)
        else:
            distribution = packing.distribution_from_name(args.distribution, args.mean, args.std)
            footprint = tuple(args.footprint) if args.footprint else None
            n = packing.random_bed_count(args.porosity, args.n, footprint, distribution)
            what = f"--n {args.n}" if args.n is not None else \
                f"--footprint {args.footprint[0]:g} {args.footprint[1]:g}" if footprint else "the default --n"
            check_memory(n, what, per_particle=PACK_BYTES_PER_PARTICLE)
            bed = packing.random_bed(porosity=args.porosity, n=args.n, footprint=footprint,
                                     distribution=distribution, seed=args.seed, periodic=args.periodic,
                                     bulk_margin=args.bulk_margin)
        metrics = packing.metrics(bed, bulk_margin=getattr(args, "bulk_margin", 2.0))
    except packing.PackingError as exc:
        raise SceneError(_pack_message(str(exc))) from None
    if args.out:
        write_output_file("--out", args.out, lambda path: packing.save_bed(bed, path))
    if args.plot:
        write_output_file("--plot", args.plot, lambda path: packing.plot_bed(bed, path))
    if args.json:
        print(json.dumps(metrics))
    else:
        for key in ("n", "bulk_porosity", "global_porosity", "mean_coordination", "max_overlap_ratio", "top"):
            if key in metrics:
                print(f"{key}: {metrics[key]}")
        if "size_stats" in metrics:
            print(f"size_stats: {metrics['size_stats']}")
        if args.out:
            print(f"saved {args.out}")
    return 0


def cmd_prepare(args):
    from .io.output import check_output_file, summary_json, write_output_file

    apply_max_memory(args)
    check_output_file("--out", args.out, (".npz",))
    from .scene import load_scene

    scene = load_scene(args.scene, list(args.set or []))
    if scene.bed is None or scene.bed.kind == "file":
        kind = "none" if scene.bed is None else f'"{scene.bed.kind}"'
        raise SceneError(f"bed.kind = {kind}: prepare needs a [bed] that is generated (kind = \"random\" or "
                         f"\"cubic_lattice\"); a file bed is prepared already")
    # the bed alone: no incident, no explicit particles (a prepared bed does not depend on the impact)
    from .scene.parse import scene_from_dict

    raw = {k: v for k, v in scene.raw.items() if k not in ("impact", "particles")}
    scene = scene_from_dict(raw, source=scene.source, stem=scene.stem, base_dir=scene.base_dir)
    from .run.simulation import Simulation, wants_settling

    if scene.bed.prepared is None and not wants_settling(scene):
        why = "bed.settle = false" if scene.bed.settle is False else \
            "bed.settle is not set and the effects include neither gravity nor adhesion"
        raise SceneError(f"{why}: nothing to prepare; set bed.settle = true")
    with stdout_to_stderr(args.json) as out:
        from .run import settle

        info = sys.stderr if args.json else out
        sim = Simulation(scene, threads=args.threads, progress=not args.quiet, arch=args.arch)
        write_output_file("--out", args.out, lambda path: settle.save_prepared(path, sim))
        report = sim.settle_report
        keys = ("coordination_mean", "surface_coordination_mean", "contactless_fraction", "max_force_ratio",
                "check_kinetic_max", "bulk_porosity_before", "bulk_porosity_after", "wall_time_s")
        for key in keys:
            if key in report:
                print(f"{key}: {report[key]}", file=info)
        print(f"saved {args.out}", file=info)
        if args.json:
            out.write(summary_json(report))
    return 0


def _pack_message(text):
    """The packing library's messages name its arguments; say the command's options instead."""
    for name, option in (("pass bulk_margin=0", "pass --bulk-margin 0"), ("porosity = ", "--porosity "),
                         ("footprint = ", "--footprint "),
                         ("use a larger bed or a larger tolerance", "use a larger bed (--n, --footprint)")):
        text = text.replace(name, option)
    if text.startswith("n = "):
        text = "--n " + text[len("n = "):]
    return text


SUBCOMMAND_MODULES = ("studies.sweep", "studies.accuracy", "io.export", "studies.plot")


def _scene_run_options(parser, what):
    """The options of every command that builds a scene and runs the engine (run, prepare)."""
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scene key (repeat for more)")
    parser.add_argument("--threads", type=threads, default=None, help="CPU threads (default: all cores)")
    parser.add_argument("--arch", type=arch, default="cpu", help=f"Taichi backend: {', '.join(ARCHS)} (default cpu)")
    parser.add_argument("--max-memory", type=memory_size, metavar="SIZE",
                        help=f"memory {what} may use, e.g. 8G (default: the memory available now)")


def build_parser():
    from . import __version__

    parser = OneLineParser(prog="taichi-dem", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"taichi-dem {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scene file")
    run.add_argument("scene", nargs="?")
    run.add_argument("--resume", metavar="DIR", help="continue a checkpointed run in DIR")
    run.add_argument("--checkpoint-every", type=nonnegative_int, metavar="STEPS",
                     help="write DIR/checkpoint.npz every STEPS (0: never)")
    run.add_argument("--out", help="output folder (default: output.dir or results/<scene stem>)")
    _scene_run_options(run, "the run")
    run.add_argument("--json", action="store_true", help="print the summary as JSON on stdout, nothing else")
    run.add_argument("--overwrite", action="store_true",
                     help="clear another run's files from the output folder first (links are removed, never "
                          "followed); without it such a folder is refused")
    run.add_argument("--quiet", "-q", action="store_true", help="nothing on stderr but errors")
    run.add_argument("--verbose", "-v", action="store_true",
                     help="more detail: versions, threads, neighbour rows, files written")
    run.set_defaults(func=cmd_run)

    pack = sub.add_parser("pack", help="build a bed: lattice or random", description="Build a bed of spheres.")
    kinds = pack.add_subparsers(dest="kind", required=True, metavar="{lattice,random}")
    lattice = kinds.add_parser("lattice", help="simple-cubic lattice of equal spheres",
                               description="A simple-cubic lattice of equal spheres, touching.")
    lattice.add_argument("--nx", type=positive_int, default=10, help="spheres along x (default 10)")
    lattice.add_argument("--ny", type=positive_int, default=10, help="spheres along y (default 10)")
    lattice.add_argument("--nz", type=positive_int, default=10, help="layers (default 10)")
    lattice.add_argument("--diameter", type=float, default=54e-6, help="sphere diameter in m (default 54e-6)")
    rand = kinds.add_parser("random", help="random bed at a target bulk porosity",
                            description="A random bed of spheres at a target bulk porosity.")
    rand.add_argument("--porosity", type=float, default=0.48, help="target bulk porosity, 0..1 (default 0.48)")
    rand.add_argument("--n", type=positive_int, default=None,
                      help="number of spheres (default: from --footprint, else 4000; 1e5 is read as 100000)")
    rand.add_argument("--footprint", type=float, nargs=2, metavar=("LX", "LY"), default=None,
                      help="bed footprint in m (default: square, from --n)")
    rand.add_argument("--mean", type=float, default=55e-6, help="number-weighted mean diameter in m (default 55e-6)")
    rand.add_argument("--std", type=float, default=6e-6, help="number-weighted SD of the diameter in m (default 6e-6)")
    rand.add_argument("--distribution", default="lognormal", help="lognormal (default) or monodisperse")
    rand.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    rand.add_argument("--periodic", action="store_true", help="periodic in x and y (default: side walls)")
    rand.add_argument("--bulk-margin", type=float, default=2.0, metavar="DIAMETERS",
                      help="mean diameters left out at the walls, floor and top when the bulk porosity is "
                           "measured and targeted (default 2; 0: the whole container)")
    for kind in (lattice, rand):
        kind.add_argument("--out", help="bed file: .npz, .vtu or .xdmf (folders are created)")
        kind.add_argument("--plot", help="PNG figure of the bed")
        kind.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
        kind.add_argument("--max-memory", type=memory_size, metavar="SIZE",
                          help="memory the bed may use, e.g. 8G (default: the memory available now)")
        kind.set_defaults(func=cmd_pack)

    prep = sub.add_parser("prepare", help="generate and prepare a scene's bed (no impact) and save it")
    prep.add_argument("scene")
    prep.add_argument("--out", required=True, help="the prepared bed, .npz (load it with [bed] kind = \"file\")")
    _scene_run_options(prep, "the bed")
    prep.add_argument("--json", action="store_true", help="print the preparation report as JSON, nothing else")
    prep.add_argument("--quiet", action="store_true", help="no progress bar")
    prep.set_defaults(func=cmd_prepare)

    # Further commands live in their own modules; each registers its parser and handler.
    import importlib

    for module in SUBCOMMAND_MODULES:
        try:
            importlib.import_module(f"taichi_dem.{module}").add_parser(sub)
        except ModuleNotFoundError as exc:
            if exc.name != f"taichi_dem.{module}":
                raise
    return parser


def _invoked_parser(parser, args):
    """(the deepest sub-command parser the arguments chose, e.g. `taichi-dem plot fig5`, its siblings)."""
    siblings = {}
    while True:
        actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not actions or getattr(args, actions[0].dest, None) not in actions[0].choices:
            return parser, siblings
        siblings = actions[0].choices
        parser = siblings[getattr(args, actions[0].dest)]


def main(argv=None):
    from .studies.lifeline import die_with_parent

    die_with_parent()               # a run started by a sweep ends with it (no-op otherwise)
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        # a typo'd option: that sub-command's usage, and the option it was probably meant to be
        sub, siblings = _invoked_parser(parser, args)
        options = [o for a in sub._actions for o in a.option_strings if o.startswith("--")]
        first = next((e.split("=")[0] for e in extra if e.startswith("-")), extra[0])
        elsewhere = [other.prog for other in siblings.values() if other is not sub
                     and any(first in a.option_strings for a in other._actions)]
        hint = f" ({first} applies to {' and '.join(elsewhere)}, not {sub.prog})" if elsewhere and first not in options \
            else did_you_mean(first, options)
        sub.print_usage(sys.stderr)
        sub.error(f"unrecognized arguments: {' '.join(extra)}{hint}")
    try:
        return args.func(args)
    except SceneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except GuardTrip as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except SceneInterrupted as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
