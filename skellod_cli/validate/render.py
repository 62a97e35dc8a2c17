"""A Report as text (grouped by file), JSON, JUnit XML or GitHub workflow commands."""

from __future__ import annotations

import json

from skellod_cli.errors import UsageError
from skellod_cli.validate.codes import ERROR, FORMATS, INFO, WARNING
from skellod_cli.validate.model import Finding, Report

_COLORS = {ERROR: "\x1b[31;1m", WARNING: "\x1b[33m", INFO: "\x1b[36m"}
_BOLD, _GREEN, _RESET = "\x1b[1m", "\x1b[32m", "\x1b[0m"


def render(report: Report, fmt: str = "text", color: bool = False) -> str:
    """The report in one of FORMATS, as the text to print."""
    if fmt == "text":
        return render_text(report, color)
    if fmt == "json":
        return json.dumps(render_json(report), indent=2) + "\n"
    if fmt == "junit":
        return render_junit(report)
    if fmt == "github":
        return render_github(report)
    raise UsageError(f"unknown format '{fmt}'; use {', '.join(FORMATS)}")


def render_text(report: Report, color: bool = False) -> str:
    """Findings grouped by file, one line each, and a summary line; ANSI colors when `color`."""

    def paint(text: str, code: str) -> str:
        return f"{code}{text}{_RESET}" if color else text

    by_file: dict[str, list[Finding]] = {}
    for f in report.findings:
        by_file.setdefault(f.file, []).append(f)
    lines = []
    for result in report.results:
        found = by_file.get(result.file, [])
        if not found:
            lines.append(f"{paint(result.file, _BOLD)}: {paint('ok', _GREEN)}")
            continue
        lines.append(f"{paint(result.file, _BOLD)}: {_counts(found)}")
        for f in found:
            where = f"  [{f.pointer}]" if f.pointer else ""
            khronos = f" ({f.khronos} x{f.count})" if f.khronos else ""
            lines.append(f"  {paint(f'{f.severity:<7}', _COLORS[f.severity])} {f.code}{khronos}: "
                         f"{f.message}{where}")
    s = report.summary
    lines.append("")
    lines.append(f"{s['files']} file(s) checked: {s['errors']} error(s), {s['warnings']} "
                 f"warning(s), {s['info']} info" + (f"; {s['unreadable']} unreadable"
                                                   if s["unreadable"] else ""))
    return "\n".join(lines) + "\n"


def _counts(findings: list[Finding]) -> str:
    parts = []
    for sev, word in ((ERROR, "error"), (WARNING, "warning"), (INFO, "info")):
        n = sum(1 for f in findings if f.severity == sev)
        if n:
            parts.append(f"{n} {word}{'s' if n > 1 and sev != INFO else ''}")
    return ", ".join(parts)


def render_json(report: Report) -> dict:
    """{"files": [...], "findings": [{"file", "code", "severity", "message", "pointer",
    "khronos", "count"}], "summary": {...}}."""
    return {"files": report.files, "findings": [f.as_json() for f in report.findings],
            "summary": report.summary}


def render_junit(report: Report) -> str:
    """JUnit XML: a testsuite per file, a testcase per rule that ran on it.

    Error findings are <failure>s, an unreadable file is an <error> (the tests could not run),
    warnings and info go to the testcase's <system-out>, ignored rules are <skipped>.
    """
    import xml.etree.ElementTree as ET

    by_key: dict[tuple[str, str], list[Finding]] = {}
    for f in report.findings:
        by_key.setdefault((f.file, f.code), []).append(f)
    root = ET.Element("testsuites", name="skellod validate")
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for result in report.results:
        suite = ET.SubElement(root, "testsuite", name=result.file)
        counts = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
        for code in result.rules:
            case = ET.SubElement(suite, "testcase", name=code, classname=result.file)
            counts["tests"] += 1
            if code in report.ignored:
                ET.SubElement(case, "skipped", message="ignored with --ignore")
                counts["skipped"] += 1
                continue
            found = by_key.get((result.file, code), [])
            errors = [f for f in found if f.severity == ERROR]
            if errors:
                kind = "error" if code == "unreadable" else "failure"
                node = ET.SubElement(case, kind, message=errors[0].message, type=code)
                node.text = "\n".join(_described(f) for f in errors)
                counts["errors" if kind == "error" else "failures"] += 1
            others = [f for f in found if f.severity != ERROR]
            if others:
                ET.SubElement(case, "system-out").text = "\n".join(
                    f"{f.severity}: {_described(f)}" for f in others)
        for key, value in counts.items():
            suite.set(key, str(value))
            totals[key] += value
    for key, value in totals.items():
        root.set(key, str(value))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def render_github(report: Report) -> str:
    """GitHub workflow commands: `::error file=...,line=...,title=CODE::message` per finding."""
    kinds = {ERROR: "error", WARNING: "warning", INFO: "notice"}
    lines = []
    for f in report.findings:
        props = [f"file={_gh_prop(f.sidecar or f.file if f.line is not None else f.file)}"]
        if f.line is not None:
            props.append(f"line={f.line}")
        props.append(f"title={_gh_prop(f.code)}")
        lines.append(f"::{kinds[f.severity]} {','.join(props)}::{_gh_data(_described(f))}")
    s = report.summary
    lines.append(f"skellod validate: {s['files']} file(s), {s['errors']} error(s), "
                 f"{s['warnings']} warning(s)")
    return "\n".join(lines) + "\n"


def _described(f: Finding) -> str:
    """The message, naming the Khronos code where there is one."""
    return f"{f.message} [Khronos {f.khronos}]" if f.khronos else f.message


def _gh_data(text: str) -> str:
    return text.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _gh_prop(text: str) -> str:
    return _gh_data(text).replace(":", "%3A").replace(",", "%2C")

