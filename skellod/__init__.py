"""skellod's Python API: every command as a call with its options, defaults and result.

    import skellod
    result = skellod.build("Fox.glb", skellod.BuildOptions(out_dir="out"))

Failures raise `SkellodError` subclasses carrying the command line's exit code. Names are
imported on first use, so `import skellod` stays fast; the implementation is `skellod_cli`.
"""

from __future__ import annotations

import importlib
import importlib.util

from skellod_cli import __version__

# public name -> "module:attribute"
_EXPORTS = {
    "build": "skellod_cli.pipeline:build",
    "BuildOptions": "skellod_cli.pipeline:BuildOptions",
    "BUILD_DEFAULTS": "skellod_cli.pipeline:BUILD_DEFAULTS",
    "BuildResult": "skellod_cli.pipeline:BuildResult",
    "verify": "skellod_cli.api:verify",
    "VerifyOptions": "skellod_cli.verify:VerifyOptions",
    "VERIFY_DEFAULTS": "skellod_cli.verify:VERIFY_DEFAULTS",
    "VerifyResult": "skellod_cli.api:VerifyResult",
    "validate": "skellod_cli.api:validate",
    "ValidateOptions": "skellod_cli.validate:ValidateOptions",
    "VALIDATE_DEFAULTS": "skellod_cli.validate:VALIDATE_DEFAULTS",
    "ValidateResult": "skellod_cli.api:ValidateResult",
    "inspect": "skellod_cli.inspect:inspect",
    "InspectOptions": "skellod_cli.inspect:InspectOptions",
    "INSPECT_DEFAULTS": "skellod_cli.inspect:INSPECT_DEFAULTS",
    "InspectResult": "skellod_cli.inspect:InspectResult",
    "init": "skellod_cli.init:init",
    "InitOptions": "skellod_cli.init:InitOptions",
    "INIT_DEFAULTS": "skellod_cli.init:INIT_DEFAULTS",
    "InitResult": "skellod_cli.init:InitResult",
    "analyze": "skellod_cli.analyze:analyze",
    "AnalyzeOptions": "skellod_cli.analyze:AnalyzeOptions",
    "ANALYZE_DEFAULTS": "skellod_cli.analyze:ANALYZE_DEFAULTS",
    "AnalyzeResult": "skellod_cli.analyze:AnalyzeResult",
    "batch": "skellod_cli.batch:run",
    "BatchOptions": "skellod_cli.batch:BatchOptions",
    "BATCH_DEFAULTS": "skellod_cli.batch:BATCH_DEFAULTS",
    "BatchResult": "skellod_cli.batch:BatchResult",
    "SkellodError": "skellod_cli.errors:SkellodError",
    "InputError": "skellod_cli.errors:InputError",
    "ConfigError": "skellod_cli.errors:ConfigError",
    "UnreadableConfig": "skellod_cli.errors:UnreadableConfig",
    "UsageError": "skellod_cli.errors:UsageError",
    "WriteError": "skellod_cli.errors:WriteError",
    "Unsupported": "skellod_cli.errors:Unsupported",
    "Progress": "skellod_cli.progress:Progress",
    "StderrProgress": "skellod_cli.progress:StderrProgress",
    "SILENT": "skellod_cli.progress:SILENT",
}


def _present(target: str) -> bool:
    return importlib.util.find_spec(target.partition(":")[0]) is not None


__all__ = ["__version__", *(name for name, target in _EXPORTS.items() if _present(target))]


def __getattr__(name: str):
    target = _EXPORTS.get(name)
    if target is None or not _present(target):
        raise AttributeError(f"module 'skellod' has no attribute {name!r}")
    module, _, attribute = target.partition(":")
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__():
    return sorted(__all__)
