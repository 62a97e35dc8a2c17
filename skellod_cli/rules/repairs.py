"""The problems of a readable input that `build` repairs in its outputs, or carries over.

`build` reports each as a warning (the message and what it did); `validate` reports the same
problems, found by the same rules, as findings of the same codes.
"""

from __future__ import annotations

from skellod_cli.gltf_io import Document
from skellod_cli.gltf_io.influences import read_joints, read_weights
from skellod_cli.rules import Problem
from skellod_cli.rules import animation as animation_rules
from skellod_cli.rules import influences as influence_rules
from skellod_cli.rules import nodes as node_rules
from skellod_cli.rules import skins as skin_rules
from skellod_cli.rules import views as view_rules
from skellod_cli.skeleton import node_parents

# code -> what build does about it
REPAIRS = {
    "ibm-count": "only the matrices of the joints are written",
    "ibm-strided": "rewritten tightly packed",
    "ibm-not-affine": "their last row is set to 0 0 0 1",
    "no-common-root": "carried into the output unchanged",
    "skin-node-without-mesh": "their skin, which moves nothing, is left out of the outputs",
    "skin-mesh-not-skinned": "their skin, which moves nothing, is left out of the outputs",
    "weights-not-normalized": "renormalized",
    "weights-duplicate-joint": "the slots are merged",
    "anim-data-strided": "rewritten tightly packed",
    "anim-times-no-bounds": "min and max are written",
    "node-rotation-out-of-range": "normalized",
    "node-rotation-not-unit": "normalized",
    "node-matrix-and-trs": "the translation, rotation and scale beside it are left out: skellod "
                           "plays the matrix",
    "anim-target-matrix": "the node is written with the translation, rotation and scale of its "
                          "matrix, which skellod plays the channels over",
    "anim-weights-no-morphs": "left out: they move nothing",
    "accessor-offset-unaligned": "written aligned",
    "accessor-total-offset-unaligned": "written aligned",
    "skin-attributes-unaligned": "written aligned",
    "skin-attributes-unstrided": "written in buffer views of their own",
    "view-usage-conflict": "written in buffer views of their own",
    "anim-structure-empty": "it is written with one channel holding a joint still, so the clip "
                            "keeps its place and moves nothing",
    "anim-property-undefined": "it is written with one channel holding a joint still, so the "
                               "clip keeps its place and moves nothing",
    "anim-path-unknown": "carried into the outputs unchanged",
}


def input_problems(doc: Document) -> list[Problem]:
    """Every problem of `doc` that REPAIRS lists, in the order validate reports them."""
    gltf = doc.json
    parents = node_parents(gltf)
    out = view_rules.problems(gltf)
    for s, skin in enumerate(gltf.get("skins", [])):
        if skin.get("inverseBindMatrices") is not None:
            count = skin_rules.ibm_count(gltf, s)
            out += [count] if count else []
            out += skin_rules.ibm_values(gltf, s, doc.floats(skin["inverseBindMatrices"]))
        out += skin_rules.roots(gltf, s, list(dict.fromkeys(skin["joints"])), parents)
    out += skin_rules.ibm_strided(gltf)
    out += skin_rules.meshes_without_joints(gltf)
    for m, p, sets, s in influence_rules.skinned(gltf):
        attrs = gltf["meshes"][m]["primitives"][p]["attributes"]
        found = influence_rules.check(read_joints(doc, attrs, sets), read_weights(doc, attrs, sets),
                                      len(gltf["skins"][s]["joints"]))
        out += influence_rules.problems(gltf, m, p, s, found)
    out += animation_rules.structure_problems(gltf)
    out += animation_rules.layout_problems(gltf)
    out += node_rules.problems(gltf)
    out += animation_rules.channel_problems(gltf)
    return [p for p in out if p.code in REPAIRS]


def warning(problem: Problem) -> str:
    """The build warning for a problem of REPAIRS."""
    return f"{problem.message}; {REPAIRS[problem.code]}"
