"""`validate`: a skeleton linter for CI, collecting every finding of every file before reporting.

codes     every code with its severity and the Khronos glTF-Validator's code for it
model     options, findings, the report
reading   the reader's steps, with the problems that are rules here patched out
graph, influences, sidecar, animations   the checks by topic, over the rules in `rules/`
run       the flat list of stages each file goes through
render    text, JSON, JUnit XML, GitHub annotations
"""

from skellod_cli.validate.codes import (  # noqa: F401
    ERROR,
    FORMATS,
    INFO,
    PROFILES,
    RULES,
    SEVERITIES,
    WARNING,
    Profile,
)
from skellod_cli.validate.model import (  # noqa: F401
    VALIDATE_DEFAULTS,
    FileResult,
    Finding,
    Report,
    ValidateOptions,
    split_codes,
)
from skellod_cli.validate.render import (  # noqa: F401
    render,
    render_github,
    render_json,
    render_junit,
    render_text,
)
from skellod_cli.validate.run import run  # noqa: F401
