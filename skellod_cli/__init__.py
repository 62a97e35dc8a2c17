"""skellod: skeleton LOD for skinned glTF characters.

The Python API: every command is a call with its options dataclass and defaults, returning a
result object; failures raise `SkellodError` subclasses that carry the command line's exit code.

    import skellod_cli as skellod
    result = skellod.build("Fox.glb", skellod.BuildOptions(out_dir="out"))

Names are imported on first use, so `import skellod_cli` stays fast. `verify`, `validate`,
`inspect`, `init` (and `analyze`) are also the modules that implement them: calling the module
runs the command, so `skellod_cli.verify(...)` works whichever was imported first.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types

__version__ = "0.1.0"

# public name -> "module:attribute", imported on first use
_EXPORTS = {
    "build": "skellod_cli.pipeline:build",
    "BuildOptions": "skellod_cli.pipeline:BuildOptions",
    "BUILD_DEFAULTS": "skellod_cli.pipeline:BUILD_DEFAULTS",
    "BuildResult": "skellod_cli.pipeline:BuildResult",
    "VerifyOptions": "skellod_cli.verify:VerifyOptions",
    "VERIFY_DEFAULTS": "skellod_cli.verify:VERIFY_DEFAULTS",
    "VerifyResult": "skellod_cli.api:VerifyResult",
    "ValidateOptions": "skellod_cli.validate:ValidateOptions",
    "VALIDATE_DEFAULTS": "skellod_cli.validate:VALIDATE_DEFAULTS",
    "ValidateResult": "skellod_cli.api:ValidateResult",
    "InspectOptions": "skellod_cli.inspect:InspectOptions",
    "INSPECT_DEFAULTS": "skellod_cli.inspect:INSPECT_DEFAULTS",
    "InspectResult": "skellod_cli.inspect:InspectResult",
    "InitOptions": "skellod_cli.init:InitOptions",
    "INIT_DEFAULTS": "skellod_cli.init:INIT_DEFAULTS",
    "InitResult": "skellod_cli.init:InitResult",
    "AnalyzeOptions": "skellod_cli.analyze:AnalyzeOptions",
    "ANALYZE_DEFAULTS": "skellod_cli.analyze:ANALYZE_DEFAULTS",
    "AnalyzeResult": "skellod_cli.analyze:AnalyzeResult",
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

# command module -> the function that calling it runs
_COMMANDS = {
    "verify": "skellod_cli.api:verify",
    "validate": "skellod_cli.api:validate",
    "inspect": "skellod_cli.inspect:inspect",
    "init": "skellod_cli.init:init",
    "analyze": "skellod_cli.analyze:analyze",
}



def _present(target: str) -> bool:
    return importlib.util.find_spec(target.partition(":")[0]) is not None


__all__ = ["__version__", *(n for n, t in {**_EXPORTS, **_COMMANDS}.items() if _present(t))]


def _resolve(target: str):
    module, _, attribute = target.partition(":")
    try:
        return getattr(importlib.import_module(module), attribute)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        # a command this version does not have yet
        raise AttributeError(f"skellod_cli has no {attribute!r} ({module} is missing)") from None


class _Command(types.ModuleType):
    """A command's module that runs the command when called."""

    def __call__(self, *args, **kwargs):
        return _resolve(_COMMANDS[self.__name__.rpartition(".")[2]])(*args, **kwargs)


class _Package(types.ModuleType):
    def __setattr__(self, name, value):
        # the import system binds each submodule on its package: make the commands' callable
        if name in _COMMANDS and type(value) is types.ModuleType:
            value.__class__ = _Command
        super().__setattr__(name, value)

    def __getattr__(self, name):
        if name in _COMMANDS:
            if not _present(_COMMANDS[name]):
                raise AttributeError(f"skellod_cli has no {name!r} in this version")
            return importlib.import_module(f"{__name__}.{name}")  # binds it through __setattr__
        if name in _EXPORTS:
            value = _resolve(_EXPORTS[name])
            super().__setattr__(name, value)
            return value
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(__all__))


sys.modules[__name__].__class__ = _Package
