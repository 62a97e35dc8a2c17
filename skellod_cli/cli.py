"""The `skellod` command line: parse, call the library, report. The only module importing click."""

from __future__ import annotations

import json
import signal
import sys
import traceback
from pathlib import Path

import click

from skellod_cli import __version__
from skellod_cli.errors import ConfigError, SkellodError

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
                        help="Sidecar YAML (default: <stem>.skellod.yaml beside the input).")(func)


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


@cli.command()
@INPUT
@importance_option
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Output folder (default: the current folder).")
@click.option("--format", "fmt", type=click.Choice(["glb", "gltf"]), default=None,
              help="glb (default), or gltf for .gltf + .bin.")
@click.option("--chain", is_flag=True,
              help="Also write <stem>.lods.glb: every LOD in one file on one shared vertex "
                   "buffer, linked with MSFT_lod.")
@click.option("--simplifier", type=click.Choice(["auto", "meshoptimizer", "fast-simplification"]),
              default=None,
              help="Mesh simplifier for LODs with `triangles` below 1. auto (default) uses "
                   "meshoptimizer when installed. fast-simplification needs no compiler but "
                   "ignores normals and skinning, so limbs deform worse and errors are larger.")
@resource_root_option
@json_option
@common
def build(input_path, importance, out_dir, fmt, chain, simplifier, resource_root, as_json):
    """Reorder the joints by importance and write every LOD plus the manifest.

    Writes OUT/<stem>.lod<N>.glb for LOD0 (every joint) and each LOD of the sidecar, and
    OUT/<stem>.skellod.json describing the order and the LODs.

    \b
    Example:
      skellod build CesiumMan.glb -i CesiumMan.skellod.yaml -o out/
      skellod build Fox.glb -o out/ --format gltf --json
    """
    from skellod_cli.pipeline import BUILD_DEFAULTS, BuildOptions
    from skellod_cli.pipeline import build as run_build

    options = BuildOptions(
        out_dir=out_dir or BUILD_DEFAULTS.out_dir,
        importance=importance,
        format=fmt or BUILD_DEFAULTS.format,
        resource_root=resource_root,
        chain=chain,
        simplifier=simplifier or BUILD_DEFAULTS.simplifier,
    )
    progress = _note if sys.stderr.isatty() and not as_json else (lambda _: None)
    result = run_build(input_path, options, log=progress)
    for w in result.warnings:
        _warn(w)
    if as_json:
        _emit_json({"manifest": str(Path(options.out_dir) / (input_path.stem + ".skellod.json")),
                    "files": [str(p) for p in result.files],
                    "warnings": result.warnings, **result.manifest})
        return
    m = result.manifest
    click.echo(f"{input_path.name}: {len(m['joints'])} joints in {len(m['skins'])} skin(s)")
    for lod in m["lods"]:
        exact = "" if lod["threshold_exact"] else " (threshold tied)"
        click.echo(f"  LOD{lod['level']}: {lod['bones']:>4} bones  {lod['triangles']:>7} triangles  "
                   f"{lod['max_influences']} influences  threshold {lod['importance_threshold']}"
                   f"{exact}  -> {Path(options.out_dir) / lod['file']}")
    if "chain_file" in m:
        click.echo(f"  chain    -> {Path(options.out_dir) / m['chain_file']}")
    click.echo(f"  manifest -> {Path(options.out_dir) / (input_path.stem + '.skellod.json')}")


@cli.command()
@INPUT
@importance_option
@resource_root_option
@json_option
@common
def inspect(input_path, importance, resource_root, as_json):
    """Print the joint tree, skins, influences and animations of a character.

    With a sidecar (given or found beside the input) each joint also shows its importance,
    effective importance and position in the new order.

    \b
    Example:
      skellod inspect Fox.glb
      skellod inspect CesiumMan.glb --json | jq '.joints[0]'
    """
    from skellod_cli import inspect as inspect_mod

    report = inspect_mod.report(input_path, importance, resource_root)
    if as_json:
        _emit_json(report)
    else:
        click.echo(inspect_mod.render(report), nl=False)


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

    path, text = init_mod.write_sidecar(input_path, out_path, force, resource_root)
    if as_json:
        _emit_json({"file": str(path)})
    else:
        click.echo(f"wrote {path} ({text.count(chr(10))} lines)")


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the command, maps failures to exit codes and one-line messages."""
    signal.signal(signal.SIGTERM, _interrupt)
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
    sys.exit(0)


def _interrupt(signum, frame):
    raise KeyboardInterrupt
