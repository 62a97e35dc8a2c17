"""Where every output file of `build` starts: the input document, with what build repairs in
the whole file (`rules.repairs.REPAIRS`) already applied."""

from __future__ import annotations

from skellod_cli.animations import drop_weights_without_morphs, fill_empty
from skellod_cli.character import Character
from skellod_cli.gltf_io.writer import Output
from skellod_cli.rules import nodes as node_rules


def repaired_output(ch: Character) -> Output:
    """A fresh output of `ch`'s document: node transforms as skellod plays them, no weights
    channels without morph targets, no animation without channels."""
    out = Output(ch.doc)
    node_rules.repaired(out.json)
    drop_weights_without_morphs(out)
    fill_empty(out, ch)
    return out
