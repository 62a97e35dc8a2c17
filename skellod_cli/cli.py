"""The `skellod` command line: parse, call the library, report. The only module importing click."""

from __future__ import annotations

import dataclasses
import functools
import json
import signal
import sys
import traceback
from pathlib import Path

import click

from skellod_cli import __version__, progress
from skellod_cli.errors import ConfigError, SkellodError, UsageError

EXIT_INTERNAL = 70


class _State:
    debug = False


def _emit_json(payload) -> None:
    click.echo(json.dumps(payload, indent=2))


def _warn(text: str) -> None:
    click.echo(f"skellod: warning: {text}", err=True)


def _note(text: str) -> None:
    click.echo(f"skellod: {text}", err=True)


def common(func):
    """Options every command takes."""
    func = click.option("--debug", is_flag=True, help="Show a traceback on errors.",
                        callback=_set_debug, expose_value=False, is_eager=True)(func)
    return func


def _set_debug(ctx, param, value):
    if value:
        _State.debug = True
    return value


def json_option(func):
    return click.option("--json", "as_json", is_flag=True,
                        help="Machine-readable output on stdout.")(func)


def resource_root_option(func):
    return click.option("--resource-root", type=click.Path(file_okay=False, path_type=Path),
                        help="Folder that buffer and image URIs may resolve into "
                             "(default: the asset's folder).")(func)


def importance_option(func):
    return click.option("-i", "--importance", type=click.Path(dir_okay=False, path_type=Path),
                        help="Sidecar YAML, used alone (default: <stem>.skellod.yaml beside the "
                             "input over the nearest folder profile skellod.yaml).")(func)


def verbosity(verbose_help: str):
    """-q/--quiet and -v/--verbose; the command checks them with `_check_verbosity`."""
    def decorate(func):
        func = click.option("-v", "--verbose", is_flag=True, help=verbose_help)(func)
        return click.option("-q", "--quiet", is_flag=True,
                            help="Print nothing but errors (and --json output): no progress, "
                                 "warnings or summary.")(func)
    return decorate


def _check_verbosity(quiet: bool, verbose: bool) -> None:
    if quiet and verbose:
        raise UsageError("--quiet and --verbose contradict each other; give one")


def _progress(quiet: bool, as_json: bool) -> progress.Progress:
    """A progress line on stderr when it is a terminal, unless output must stay quiet or clean."""
    return progress.StderrProgress() if sys.stderr.isatty() and not (quiet or as_json) \
        else progress.SILENT


def _timings(timings: dict[str, float]) -> None:
    """One stderr line per stage, then the total."""
    width = max(map(len, timings))
    for stage, seconds in [*timings.items(), ("total", sum(timings.values()))]:
        _note(f"{stage:<{width}}  {seconds:8.3f} s")


INPUT = click.argument("input_path", metavar="INPUT", type=click.Path(path_type=Path))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="skellod")
@click.option("--debug", is_flag=True, help="Show a traceback on errors.", callback=_set_debug,
              expose_value=False, is_eager=True)
def cli():
    """Skeleton LOD for skinned glTF characters.

    Sorts a character's joints by importance, parents first, so that any prefix of the joint
    array is a valid sub-skeleton, rebinds every skin to that order and writes reduced-bone LODs
    that play the original animations.

    \b
    Example:
      skellod init Fox.glb            # writes Fox.skellod.yaml to edit
      skellod build Fox.glb -o out/   # writes out/Fox.lod0.glb ... and out/Fox.skellod.json
    """


# build's options, declared once: `build` and `batch` both take them, as one BuildOptions
BUILD_OPTIONS = {
    "importance": importance_option,
    "format": click.option(
        "--format", "format", type=click.Choice(["glb", "gltf"]), default=None,
        help="glb (default; a .vrm input keeps .vrm), or gltf for .gltf + .bin."),
    "chain": click.option(
        "--chain", is_flag=True, default=None,
        help="Also write <stem>.lods.glb: every LOD in one file on one shared vertex buffer, "
             "linked with MSFT_lod."),
    "verify": click.option(
        "--verify", is_flag=True, default=None,
        help="Play every clip on the written LODs and record each LOD's error in the manifest."),
    "simplifier": click.option(
        "--simplifier", default=None,
        type=click.Choice(["auto", "almeshopt", "meshoptimizer", "fast-simplification"]),
        help="Mesh simplifier for LODs with `triangles` below 1. auto (default) uses "
             "almeshopt, else meshoptimizer, when installed. fast-simplification runs anywhere "
             "but ignores normals and skinning, so limbs deform worse and errors are larger."),
    "lock_borders": click.option(
        "--lock-borders", is_flag=True, default=None,
        help="Keep open mesh borders exactly, so separate pieces that meet at a border cannot "
             "crack; coarse LODs may then stay above their triangle target."),
    "keep_animations": click.option(
        "--keep-animations", is_flag=True, default=None,
        help="Keep every animation channel in every LOD. By default LOD files drop the "
             "channels of joints that move nothing the LOD draws."),
    "textures": click.option(
        "--textures", type=click.Choice(["embed", "reference"]), default=None,
        help="embed (default): every output holds its images. reference: write each image "
             "once beside the outputs, as <stem>.image<i>.<ext>, and refer to it."),
    "resource_root": resource_root_option,
}


def build_options(func):
    """Adds BUILD_OPTIONS to a command, which receives them as one BuildOptions named
    `build_options`: `build` and `batch` share them, so the two cannot drift apart."""

    @functools.wraps(func)
    def command(*args, **kwargs):
        from skellod_cli.pipeline import BuildOptions

        given = {name: kwargs.pop(name) for name in BUILD_OPTIONS}
        kwargs["build_options"] = BuildOptions(**{k: v for k, v in given.items()
                                                  if v is not None})
        return func(*args, **kwargs)

    for option in reversed(BUILD_OPTIONS.values()):
        command = option(command)
    return command


@cli.command()
@INPUT
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Output folder (default: the current folder).")
@build_options
@verbosity("Also print the seconds each stage took (read, order, rebind, reduce, simplify, "
           "write, verify) on stderr.")
@json_option
@common
def build(input_path, build_options, out_dir, quiet, verbose, as_json):
    """Reorder the joints by importance and write every LOD plus the manifest.

    Writes OUT/<stem>.lod<N>.glb for LOD0 (every joint) and each LOD of the sidecar, and
    OUT/<stem>.skellod.json describing the order and the LODs.

    \b
    Example:
      skellod build CesiumMan.glb -i CesiumMan.skellod.yaml -o out/
      skellod build Fox.glb -o out/ --chain --verify
      skellod build Fox.glb -o out/ --format gltf --json
      skellod build Fox.glb -o out/ -v    # per-stage timings on stderr
    """
    from skellod_cli.pipeline import BUILD_DEFAULTS
    from skellod_cli.pipeline import build as run_build

    _check_verbosity(quiet, verbose)

    options = dataclasses.replace(build_options, out_dir=out_dir or BUILD_DEFAULTS.out_dir)
    result = run_build(input_path, options, _progress(quiet, as_json))
    if not quiet:
        for w in result.warnings:
            _warn(w)
    if verbose:
        _timings(result.timings)
    if as_json:
        _emit_json(result.to_json())
        return
    if quiet:
        return
    m = result.manifest
    click.echo(f"{input_path.name}: {len(m['joints'])} joints in {len(m['skins'])} skin(s)")
    for lod in m["lods"]:
        exact = "" if lod["threshold_exact"] else " (threshold tied)"
        if "error_rel" in lod:
            exact += f"  error {100 * lod['error_rel']:.3g}%"
        click.echo(f"  LOD{lod['level']}: {lod['bones']:>4} bones  {lod['triangles']:>7} triangles  "
                   f"{lod['max_influences']} influences  threshold {lod['importance_threshold']}"
                   f"{exact}  {_size(lod['bytes'])}  -> {Path(options.out_dir) / lod['file']}")
    if "chain_file" in m:
        click.echo(f"  chain    {_size(m['chain_bytes'])}  -> {Path(options.out_dir) / m['chain_file']}")
    click.echo(f"  manifest -> {result.manifest_path}")


def _size(n: int) -> str:
    return f"{n / 1024:.1f} KB" if n < 1024 * 1024 else f"{n / 1024 / 1024:.2f} MB"


@cli.command()
@INPUT
@importance_option
@resource_root_option
@json_option
@common
def inspect(input_path, importance, resource_root, as_json):
    """Print the joint tree, skins, influences and animations of a character.

    With a sidecar (given, found beside the input, or a folder profile skellod.yaml above it)
    each joint also shows its importance, effective importance and position in the new order.

    \b
    Example:
      skellod inspect Fox.glb
      skellod inspect CesiumMan.glb --json | jq '.joints[0]'
    """
    from skellod_cli import inspect as inspect_mod

    result = inspect_mod.inspect(input_path, inspect_mod.InspectOptions(
        importance=importance, resource_root=resource_root))
    if as_json:
        _emit_json(result.to_json())
    else:
        click.echo(result.text(), nl=False)


@cli.command()
@INPUT
@click.option("-o", "--out", "out_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Where to write the YAML (default: <stem>.skellod.yaml beside the input).")
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
@resource_root_option
@json_option
@common
def init(input_path, out_path, force, resource_root, as_json):
    """Write a starter sidecar YAML listing every joint with a suggested importance.

    Importances are suggested from the skin weight each joint's subtree carries, so an artist
    only edits numbers.

    \b
    Example:
      skellod init Fox.glb                 # writes Fox.skellod.yaml
      skellod init Fox.glb -o fox.yaml --force
    """
    from skellod_cli import init as init_mod

    result = init_mod.init(input_path, init_mod.InitOptions(out=out_path, force=force,
                                                            resource_root=resource_root))
    if as_json:
        _emit_json(result.to_json())
    else:
        click.echo(f"wrote {result.path} ({result.lines} lines)")


@cli.command()
@INPUT
@click.option("-o", "--out", "out_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Where to write the YAML (default: <stem>.skellod.yaml beside the input).")
@click.option("--clip", "clips", multiple=True, metavar="NAME|INDEX",
              help="Clip to play (repeatable); default every clip.")
@click.option("--fps", type=float, default=None,
              help="Samples per second, plus every key time (default 30).")
@click.option("--merge", is_flag=True,
              help="Keep the existing sidecar's values, lods and validate targets; fill in the "
                   "joints it does not set.")
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
@click.option("--curve", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the deviation against the joints kept, as .png (needs "
                   "skellod[plot]) or .csv.")
@click.option("-q", "--quiet", is_flag=True,
              help="Print nothing but errors (and --json output): no progress, notices or summary.")
@resource_root_option
@json_option
@common
def analyze(input_path, out_path, clips, fps, merge, force, curve, quiet, resource_root, as_json):
    """Compute importances from the character's animations and write them as a sidecar.

    Removes joints one at a time, always the one that moves the skinned surface least over
    every sampled frame (mirror pairs together); a joint's importance is the deviation, in
    percent of the size, at which it goes. Suggests LODs at 0.5 %, 1 % and 2 % error.

    \b
    Example:
      skellod analyze Fox.glb                        # writes Fox.skellod.yaml
      skellod analyze Fox.glb --clip Run --curve fox.png --force
      skellod analyze Fox.glb --merge                # keeps hand-set values in Fox.skellod.yaml
    """
    from skellod_cli import analyze as analyze_mod

    defaults = analyze_mod.ANALYZE_DEFAULTS
    options = analyze_mod.AnalyzeOptions(
        out=out_path, clips=tuple(clips), fps=fps if fps is not None else defaults.fps,
        merge=merge, force=force, curve=curve, resource_root=resource_root)
    result = analyze_mod.analyze(input_path, options, _progress(quiet, as_json))
    for note in [] if quiet else result.notes:
        _note(note)
    if as_json:
        _emit_json(result.to_json())
        return
    if quiet:
        return
    click.echo(f"wrote {result.path}: {len(result.importance)} joints from {result.frames} "
               f"frames, {len(result.pairs)} mirror pair(s)")
    for bones, level in result.lods:
        click.echo(f"  {bones:>4} bones within {100 * level:g}% of the size")
    if result.curve is not None:
        click.echo(f"deviation curve -> {result.curve}")


@cli.command()
@click.argument("input_path", metavar="INPUT", type=click.Path(path_type=Path))
@click.argument("manifest", type=click.Path(path_type=Path))
@click.option("--clip", "clips", multiple=True, metavar="NAME|INDEX",
              help="Clip to play (repeatable); default every clip.")
@click.option("--fps", type=float, default=None, help="Samples per second, plus every key time "
              "(default 30).")
@click.option("--times", default=None, metavar="T1,T2,...", help="Explicit sample times in seconds.")
@click.option("--max-error", type=float, default=None,
              help="Allowed error as a fraction of the bind-pose diagonal (default: each "
                   "LOD's max_error from the sidecar; LOD0 is always held to 1e-5).")
@click.option("--curve", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the error against every bone count, as .png or .csv.")
@resource_root_option
@json_option
@common
def verify(input_path, manifest, clips, fps, times, max_error, curve, resource_root, as_json):
    """Play every animation on the input and on each LOD and report the deviation.

    Exit 0 when every LOD is within its bound, 1 when any is over, 2 on bad input.

    \b
    Example:
      skellod verify CesiumMan.glb out/CesiumMan.skellod.json
      skellod verify Fox.glb out/Fox.skellod.json --clip Run --max-error 0.02 --json
      skellod verify Fox.glb out/Fox.skellod.json --curve fox.png
    """
    from skellod_cli import verify as verify_mod
    from skellod_cli.errors import UsageError

    try:
        parsed = tuple(float(t) for t in times.split(",") if t.strip()) if times else None
    except ValueError:
        raise UsageError(f"--times takes numbers separated by commas, not '{times}'") from None
    options = verify_mod.VerifyOptions(
        clips=tuple(clips),
        fps=fps if fps is not None else verify_mod.VERIFY_DEFAULTS.fps,
        times=parsed,
        max_error=max_error,
        resource_root=resource_root,
    )
    shown = _progress(False, as_json)
    report = verify_mod.run(input_path, manifest, options, shown)
    if curve is not None:
        ks, errors = verify_mod.error_curve(input_path, manifest, options, shown)
        lod_bones = [lod["bones"] for lod in report["lods"]]
        verify_mod.write_curve(curve, ks, errors, lod_bones, report["diagonal"])
        report["curve"] = str(curve)
    if as_json:
        _emit_json(report)
    else:
        click.echo(verify_mod.render(report), nl=False)
        if curve is not None:
            click.echo(f"error curve -> {curve}")
    if not report["passed"]:
        sys.exit(1)


@cli.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@importance_option
@click.option("--max-bones", type=click.IntRange(min=1), default=None, help="Joints per skin.")
@click.option("--max-influences", type=click.IntRange(1, 8), default=None,
              help="Weighted joints per vertex.")
@click.option("--max-depth", type=click.IntRange(min=1), default=None,
              help="Joints on the longest chain from a root.")
@click.option("--profile", default=None, metavar="NAME",
              help="Named limits: mobile, webgl, desktop, renormalizing (see the README).")
@click.option("--format", "fmt", type=click.Choice(["text", "json", "junit", "github"]),
              default=None, help="Report format (default text).")
@click.option("--strict", is_flag=True,
              help="Treat warnings as errors, except advice on joint names and unweighted joints.")
@click.option("--ignore", default=None, metavar="CODE,...", help="Codes to leave out.")
@resource_root_option
@json_option
@common
def validate(paths, importance, max_bones, max_influences, max_depth, profile, fmt, strict,
             ignore, resource_root, as_json):
    """Lint skeletons for CI: every finding of every file, with stable codes.

    PATH may be files or folders (searched recursively for .gltf, .glb, .vrm). Exit 0 when no
    errors, 1 when any error, 2 when an input cannot be read at all.

    \b
    Example:
      skellod validate characters/ --profile mobile
      skellod validate hero.glb -i hero.skellod.yaml --format json
      skellod validate exports/ --format junit --strict > report.xml
    """
    from skellod_cli import validate as validate_mod

    options = validate_mod.ValidateOptions(
        importance=importance, max_bones=max_bones, max_influences=max_influences,
        max_depth=max_depth, profile=profile, strict=strict,
        ignore=validate_mod.split_codes(ignore), resource_root=resource_root,
    )
    report = validate_mod.run(list(paths), options)
    fmt = "json" if as_json else (fmt or "text")
    if fmt == "json":
        _emit_json(validate_mod.render_json(report))
    else:
        color = fmt == "text" and sys.stdout.isatty()
        click.echo(validate_mod.render(report, fmt, color), nl=False)
    sys.exit(report.exit_code)


@cli.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              required=True, help="Output folder; a character found at FOLDER/a/b.glb writes "
                                  "its outputs to OUT/a/.")
@build_options
@click.option("-j", "--jobs", type=click.IntRange(min=0), default=None,
              help="Characters built at once, each in a process of its own; 0 (default) "
                   "means one per CPU.")
@click.option("--force", is_flag=True,
              help="Rebuild every character, also those whose outputs are up to date.")
@click.option("--fail-fast", is_flag=True,
              help="Stop at the first failure: characters not started yet are cancelled.")
@click.option("--shard", default=None, metavar="I/N",
              help="Build only shard I of N (1-based), picked by a hash of each character's "
                   "path, so N machines can share one library and one output folder.")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the builds on a Dask distributed cluster (tcp://host:8786) instead of "
                   "local processes; needs skellod[dask] and the same paths on every worker.")
@click.option("--report", "report_path", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Also write the JSON report (per character: status, error, "
                                 "outputs, timings, LODs) to this file.")
@click.option("-q", "--quiet", is_flag=True,
              help="Print nothing but errors (and --json output): no progress bar or summary.")
@json_option
@common
def batch(paths, out_dir, build_options, jobs, force, fail_fast, shard, scheduler, report_path,
          quiet, as_json):
    """Build every character in the given folders (recursively) and files.

    Each character is built as `build` would, with its sidecar (<stem>.skellod.yaml) over the
    nearest folder profile (skellod.yaml) up to the folder given. Characters whose outputs are
    up to date are skipped. Exit 0 when every character built or was up to date, 1 when any
    failed; a failed character leaves no output and does not stop the others.

    \b
    Example:
      skellod batch characters/ -o build/lods --report build/report.json
      skellod batch characters/ -o build/lods --shard 2/4
      skellod batch characters/ -o build/lods --scheduler tcp://scheduler:8786
    """
    from skellod_cli import batch as batch_mod

    options = batch_mod.BatchOptions(
        build=dataclasses.replace(build_options, out_dir=out_dir),
        jobs=batch_mod.BATCH_DEFAULTS.jobs if jobs is None else jobs,
        force=force,
        fail_fast=fail_fast,
        shard=batch_mod.parse_shard(shard) if shard else None,
        scheduler=scheduler,
        report=report_path,
    )
    result = batch_mod.run(list(paths), options, _progress(quiet, as_json))
    for f in result.files:
        if f.error:
            click.echo(f.error, err=True)
    if as_json:
        _emit_json(result.to_json())
    elif not quiet:
        click.echo(batch_mod.render(result, out_dir), nl=False)
    sys.exit(result.exit_code)


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the command, maps failures to exit codes and one-line messages."""
    # also when started from a shell that ignores SIGINT for background jobs: an interrupted
    # run must still clean up after itself
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    _State.debug = False
    try:
        cli.main(args=argv, prog_name="skellod", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("skellod: interrupted", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(2 if exc.exit_code not in (0,) else 0)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        click.echo("skellod: interrupted; no output was left behind", err=True)
        sys.exit(130)
    except SkellodError as exc:
        if _State.debug:
            traceback.print_exc()
        lines = exc.lines() if isinstance(exc, ConfigError) else [exc.line()]
        for line in lines:
            click.echo(line, err=True)
        if exc.hint:
            click.echo(f"hint: {exc.hint}", err=True)
        sys.exit(exc.exit_code)
    except Exception as exc:  # anything else is a bug in skellod, not in the input
        if _State.debug:
            traceback.print_exc()
        click.echo(f"skellod: internal error: {type(exc).__name__}: {exc}", err=True)
        click.echo("hint: please report this with the input file; rerun with --debug for a "
                   "traceback", err=True)
        sys.exit(EXIT_INTERNAL)
    # the work is complete: an interrupt during interpreter shutdown must not turn it into a failure
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    sys.exit(0)


def _interrupt(signum, frame):
    raise KeyboardInterrupt
