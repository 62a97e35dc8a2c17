"""Every code `validate` reports: its severity, the Khronos glTF-Validator's code for the same
problem (None where the validator has none), and what it means.

Severities follow the glTF specification: what it says MUST hold is an error (the validator
reports it as one too), as is anything that breaks skinning, retargeting by name, the sidecar
or a target the user set; a warning deforms correctly but wastes or risks something, or is a
likely authoring mistake; info has nothing to check.
"""

from __future__ import annotations

from skellod_cli.rules.profiles import PROFILES, Profile  # noqa: F401  (part of this API)

ERROR, WARNING, INFO = "error", "warning", "info"
SEVERITIES = (ERROR, WARNING, INFO)
FORMATS = ("text", "json", "junit", "github")

# code -> (severity, Khronos code, what it means). The order is the order the checks run in.
RULES: dict[str, tuple[str, str | None, str]] = {
    "unreadable": (ERROR, None, "the file cannot be read as glTF 2.0 at all (exit code 2)"),
    "no-files": (ERROR, None, "a folder given on the command line holds no .gltf, .glb or .vrm "
                              "file"),
    "no-skins": (INFO, None, "the file has no skins, so the skeleton rules do not apply"),
    "data-compressed": (INFO, None, "accessors hold compressed or misplaced data, so the rules "
                                    "that need their values did not run on them"),
    "hierarchy-cycle": (ERROR, "NODE_LOOP", "nodes form a cycle (a node is its own ancestor or "
                                            "its own child)"),
    "hierarchy-two-parents": (ERROR, "NODE_PARENT_OVERRIDE", "a node is listed as a child of two "
                                                             "nodes"),
    "child-duplicate": (ERROR, "DUPLICATE_ELEMENTS", "a node lists the same child twice"),
    "skin-reference-missing": (ERROR, "UNRESOLVED_REFERENCE", "a node's skin, or a skin's joint, "
                               "skeleton or inverseBindMatrices, names an object that does not "
                               "exist"),
    "skin-reference-invalid": (ERROR, "INVALID_INDEX", "a node's skin, or a skin's skeleton or "
                               "inverseBindMatrices, is a negative index, or a skin's joint is "
                               "not a node index at all"),
    "skin-reference-type": (ERROR, "TYPE_MISMATCH", "a node's skin, or a skin's skeleton or "
                            "inverseBindMatrices, is not an integer"),
    "joint-duplicate": (ERROR, "DUPLICATE_ELEMENTS", "a skin lists the same node twice in its "
                                                     "joints"),
    "ibm-count": (ERROR, "INVALID_IBM_ACCESSOR_COUNT", "a skin has fewer inverse bind matrices "
                                                       "than joints"),
    "ibm-format": (ERROR, "SKIN_IBM_INVALID_FORMAT", "a skin's inverse bind matrices are not float "
                                                     "MAT4"),
    "ibm-strided": (ERROR, "SKIN_IBM_ACCESSOR_WITH_BYTESTRIDE", "inverse bind matrices sit in a "
                                                               "buffer view with a byteStride"),
    "ibm-not-affine": (ERROR, "ACCESSOR_INVALID_IBM", "an inverse bind matrix's last row is not "
                                                      "exactly (0, 0, 0, 1)"),
    "ibm-not-finite": (ERROR, "ACCESSOR_INVALID_FLOAT", "an inverse bind matrix holds NaN or "
                                                        "infinity"),
    "ibm-not-invertible": (WARNING, None, "an inverse bind matrix is singular, so its "
                                          "joint collapses the vertices"),
    "no-common-root": (ERROR, "SKIN_NO_COMMON_ROOT", "a skin's joints do not share a common root "
                                                     "node"),
    "skeleton-not-common-ancestor": (ERROR, "SKIN_SKELETON_INVALID", "skin.skeleton is not an "
                                     "ancestor (or self) of every joint of the skin"),
    "skin-node-without-mesh": (ERROR, "UNSATISFIED_DEPENDENCY", "a node has a skin but no mesh"),
    "skin-mesh-not-skinned": (ERROR, "NODE_SKIN_WITH_NON_SKINNED_MESH", "a node has a skin but "
                              "its mesh has no JOINTS_n"),
    "skin-not-in-scene": (ERROR, "NODE_SKIN_NO_SCENE", "a skinned node is in a scene that does not "
                                                       "hold its skin's joints"),
    "mesh-skinned-without-skin": (WARNING, "NODE_SKINNED_MESH_WITHOUT_SKIN", "a node uses a mesh "
                                  "with JOINTS_n but has no skin"),
    "skinned-node-not-root": (INFO, "NODE_SKINNED_MESH_NON_ROOT", "a skinned node has a parent, "
                              "whose transform does not move the mesh"),
    "skinned-node-transform": (INFO, "NODE_SKINNED_MESH_LOCAL_TRANSFORMS", "a skinned node has a "
                               "transform of its own, which does not move the mesh"),
    "node-rotation-out-of-range": (ERROR, "VALUE_NOT_IN_RANGE", "a node's rotation has a "
                                   "component outside [-1, 1] (build normalizes it)"),
    "node-rotation-not-unit": (ERROR, "ROTATION_NON_UNIT", "a node's rotation is not a unit "
                               "quaternion (build normalizes it)"),
    "node-matrix-and-trs": (ERROR, "NODE_MATRIX_TRS", "a node has both a matrix and "
                            "translation, rotation or scale (build keeps the matrix)"),
    "joint-name-duplicate": (ERROR, None, "two joints have the same name, which breaks "
                                          "retargeting and sidecar rules by name"),
    "joint-unnamed": (WARNING, None, "joints without a name (sidecars must use `#<node>`; "
                                     "retargeting by name cannot find them)"),
    "skin-attributes-unpaired": (ERROR, "MESH_PRIMITIVE_JOINTS_WEIGHTS_MISMATCH", "a primitive "
                                 "has a different number of JOINTS_n and WEIGHTS_n sets"),
    "skin-attributes-format": (ERROR, "MESH_PRIMITIVE_ATTRIBUTES_ACCESSOR_INVALID_FORMAT", "a "
                               "JOINTS_n/WEIGHTS_n accessor is not VEC4 or has a component type "
                               "glTF does not allow for it"),
    "skin-attributes-invalid": (ERROR, None, "JOINTS_n/WEIGHTS_n lack their pair, refer to no "
                                             "accessor, or differ in count from a POSITION "
                                             "listed after them"),
    "skin-attributes-count": (ERROR, "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT", "a JOINTS_n/WEIGHTS_n "
                              "accessor holds another count than the primitive's first attribute"),
    "joints-out-of-range": (ERROR, "ACCESSOR_JOINTS_INDEX_OOB", "a JOINTS_n index is not smaller "
                                                                "than the skin's joint count"),
    "weights-negative": (ERROR, "ACCESSOR_WEIGHTS_NEGATIVE", "a vertex has a negative weight (or "
                                                             "NaN or infinity)"),
    "weights-not-normalized": (ERROR, "ACCESSOR_WEIGHTS_NON_NORMALIZED", "a vertex's weights do "
                               "not sum to 1 (build renormalizes)"),
    "weights-duplicate-joint": (ERROR, "ACCESSOR_JOINTS_INDEX_DUPLICATE", "a vertex has the same "
                                "joint in two slots with weight (build merges them)"),
    "joints-zero-weight": (WARNING, "ACCESSOR_JOINTS_USED_ZERO_WEIGHT", "a JOINTS_n slot with zero "
                           "weight names a joint other than 0"),
    "joint-unweighted": (WARNING, None, "a joint with no weight, no weighted descendant joint and "
                                        "no rigid mesh under it"),
    "data-not-finite": (ERROR, "ACCESSOR_INVALID_FLOAT", "mesh data holds NaN or infinite "
                                                        "values"),
    "indices-out-of-range": (ERROR, "ACCESSOR_INDEX_OOB", "mesh indices point past the vertices "
                                                          "they index"),
    "bounds-min-mismatch": (ERROR, "ACCESSOR_MIN_MISMATCH", "an accessor's declared min is not "
                            "the minimum of its values"),
    "bounds-max-mismatch": (ERROR, "ACCESSOR_MAX_MISMATCH", "an accessor's declared max is not "
                            "the maximum of its values"),
    "bounds-below-min": (ERROR, "ACCESSOR_ELEMENT_OUT_OF_MIN_BOUND", "an accessor holds values "
                         "below its declared min"),
    "bounds-above-max": (ERROR, "ACCESSOR_ELEMENT_OUT_OF_MAX_BOUND", "an accessor holds values "
                         "above its declared max"),
    "accessor-normalized-invalid": (ERROR, "ACCESSOR_NORMALIZED_INVALID", "a float or uint32 "
                                    "accessor is marked normalized, which only 8- and 16-bit "
                                    "integers can be"),
    "accessor-stride-too-small": (ERROR, "ACCESSOR_SMALL_BYTESTRIDE", "an accessor's elements are "
                                  "longer than its buffer view's byteStride"),
    "accessor-offset-unaligned": (ERROR, "ACCESSOR_OFFSET_ALIGNMENT", "an accessor's byteOffset is "
                                  "not a multiple of its component size (build writes it "
                                  "aligned)"),
    "accessor-total-offset-unaligned": (ERROR, "ACCESSOR_TOTAL_OFFSET_ALIGNMENT", "an accessor "
                                        "starts at a byte of its buffer that is not a multiple "
                                        "of its component size (build writes it aligned)"),
    "accessor-too-long": (ERROR, "ACCESSOR_TOO_LONG", "an accessor reaches past the end of its "
                                                      "buffer view"),
    "view-too-long": (ERROR, "BUFFER_VIEW_TOO_LONG", "a buffer view reaches past the end of its "
                                                     "buffer"),
    "skin-attributes-unaligned": (ERROR, "MESH_PRIMITIVE_ACCESSOR_UNALIGNED", "a JOINTS_n/WEIGHTS_n "
                                  "accessor's byteOffset is not a multiple of 4 (build writes it "
                                  "aligned)"),
    "skin-attributes-unstrided": (ERROR, "MESH_PRIMITIVE_ACCESSOR_WITHOUT_BYTESTRIDE", "a "
                                  "JOINTS_n/WEIGHTS_n accessor shares a buffer view without a "
                                  "byteStride with another vertex attribute (build writes it in a "
                                  "view of its own)"),
    "accessor-usage-conflict": (ERROR, "ACCESSOR_USAGE_OVERRIDE", "skeleton data (JOINTS_n, "
                                "WEIGHTS_n, inverse bind matrices, animation samplers) uses an "
                                "accessor that another use claimed first"),
    "view-usage-conflict": (ERROR, "BUFFER_VIEW_TARGET_OVERRIDE", "skeleton data sits in a buffer "
                            "view that another use, or the view's target, claimed first (build "
                            "writes each use in views of its own)"),
    "bones-over-target": (ERROR, None, "a skin has more joints than the max_bones target"),
    "influences-over-target": (ERROR, None, "vertices with more influences than the "
                                            "max_influences target"),
    "depth-over-target": (ERROR, None, "joints deeper than the max_depth target (a root is "
                                       "depth 1)"),
    "sidecar-invalid": (ERROR, None, "the sidecar YAML has a problem (each with its line)"),
    "sidecar-unmatched-name": (ERROR, None, "a sidecar name or pattern matches no joint (closest "
                                            "names suggested)"),
    "sidecar-uncovered-joint": (ERROR, None, "joints get no importance and the sidecar has no "
                                             "default_importance"),
    "importance-inversion": (WARNING, None, "a joint is more important than its parent, which "
                                            "pulls the parent (and maybe more) into LODs"),
    "mirror-split": (WARNING, None, "the sidecar gives the two sides of a mirror pair different "
                                    "importance, so a cut can keep one side only"),
    "lod-bones-out-of-range": (ERROR, None, "a LOD's bone count exceeds the skeleton, or its "
                                            "importance threshold selects no joint"),
    "lod-not-decreasing": (WARNING, None, "a LOD keeps as many bones as the LOD before it, or "
                                          "more"),
    "lod-threshold-tie": (WARNING, None, "a LOD cut falls between joints of equal effective "
                                         "importance, so no importance threshold selects "
                                         "exactly that LOD"),
    "anim-data-strided": (ERROR, "ANIMATION_SAMPLER_ACCESSOR_WITH_BYTESTRIDE", "animation sampler "
                          "data sits in a buffer view with a byteStride"),
    "anim-times-no-bounds": (ERROR, "ANIMATION_SAMPLER_INPUT_ACCESSOR_WITHOUT_BOUNDS", "an "
                             "animation sampler's key times accessor has no min and max"),
    "anim-times-format": (ERROR, "ANIMATION_SAMPLER_INPUT_ACCESSOR_INVALID_FORMAT", "an animation "
                          "sampler's key times are not float SCALAR"),
    "anim-times-negative": (ERROR, "ACCESSOR_ANIMATION_INPUT_NEGATIVE", "an animation key time "
                                                                        "is negative"),
    "anim-times-not-increasing": (ERROR, "ACCESSOR_ANIMATION_INPUT_NON_INCREASING", "an animation "
                                  "sampler's key times are not strictly increasing (or not "
                                  "finite)"),
    "anim-rotation-not-unit": (ERROR, "ACCESSOR_ANIMATION_SAMPLER_OUTPUT_NON_NORMALIZED_QUATERNION",
                               "an animation rotation key is not a unit quaternion"),
    "anim-values-not-finite": (ERROR, "ACCESSOR_INVALID_FLOAT", "an animation sampler's values "
                               "hold NaN or infinity"),
    "anim-duplicate-target": (ERROR, "ANIMATION_DUPLICATE_TARGETS", "two channels of an animation "
                              "target the same node and path"),
    "anim-target-matrix": (ERROR, "ANIMATION_CHANNEL_TARGET_NODE_MATRIX", "a channel animates "
                           "translation, rotation or scale of a node defined by a matrix"),
    "anim-weights-no-morphs": (ERROR, "ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS", "a "
                               "channel animates the morph weights of a node whose mesh has no "
                               "morph targets"),
    "anim-target-skinned-node": (WARNING, "ANIMATION_CHANNEL_TARGET_NODE_SKIN", "a channel "
                                 "animates translation, rotation or scale of a skinned node, "
                                 "which does not move the mesh"),
    "anim-output-format": (ERROR, "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_FORMAT", "a "
                           "channel's values have a format glTF does not allow for its path"),
    "anim-output-count": (ERROR, "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT", "a sampler "
                          "has more values than its key times call for"),
    "anim-cubic-one-key": (ERROR, "ANIMATION_SAMPLER_INPUT_ACCESSOR_TOO_FEW_ELEMENTS", "a "
                           "CUBICSPLINE sampler has fewer than 2 keys"),
    "anim-target-missing": (ERROR, "UNRESOLVED_REFERENCE", "an animation channel targets a node "
                                                           "that does not exist"),
    "anim-target-invalid": (ERROR, "INVALID_INDEX", "an animation channel targets a negative node "
                                                    "index"),
    "anim-target-type": (ERROR, "TYPE_MISMATCH", "an animation channel's target node is not an "
                                                 "integer"),
    "skin-joints-empty": (ERROR, "EMPTY_ENTITY", "a skin's joints array is empty"),
    "skin-joints-undefined": (ERROR, "UNDEFINED_PROPERTY", "a skin has no joints array"),
    "skin-attributes-gap": (ERROR, "MESH_PRIMITIVE_INDEXED_SEMANTIC_CONTINUITY", "a primitive's "
                            "JOINTS_n or WEIGHTS_n sets are not numbered 0, 1, ... without a gap, "
                            "so glTF ignores them"),
    "anim-structure-empty": (ERROR, "EMPTY_ENTITY", "an animation's channels or samplers array is "
                                                    "empty"),
    "anim-property-undefined": (ERROR, "UNDEFINED_PROPERTY", "an animation without channels or "
                                "samplers, a channel without sampler or target, a target without "
                                "path, or a sampler without input or output"),
    "anim-reference-missing": (ERROR, "UNRESOLVED_REFERENCE", "a channel's sampler, or a "
                               "sampler's input or output, names an object that does not exist"),
    "anim-reference-invalid": (ERROR, "INVALID_INDEX", "a channel's sampler, or a sampler's input "
                               "or output, is a negative index"),
    "anim-reference-type": (ERROR, "TYPE_MISMATCH", "a channel's sampler, or a sampler's input or "
                            "output, is not an integer"),
    "anim-interpolation-unknown": (ERROR, "VALUE_NOT_IN_LIST", "a sampler's interpolation is not "
                                   "LINEAR, STEP or CUBICSPLINE, so skellod cannot play it"),
    "anim-path-unknown": (WARNING, "VALUE_NOT_IN_LIST", "a channel's target path is not one glTF "
                          "defines, so skellod (like most engines) does not play it"),
}

HIERARCHY_RULES = ("hierarchy-cycle", "hierarchy-two-parents", "child-duplicate")
NODE_RULES = ("node-rotation-out-of-range", "node-rotation-not-unit", "node-matrix-and-trs")
SKELETON_RULES = ("skin-reference-missing", "skin-reference-invalid", "skin-reference-type",
                  "joint-duplicate", "ibm-count", "ibm-format",
                  "ibm-strided", "ibm-not-affine", "ibm-not-finite", "ibm-not-invertible",
                  "no-common-root", "skeleton-not-common-ancestor", "skin-node-without-mesh",
                  "skin-mesh-not-skinned", "skin-not-in-scene", "mesh-skinned-without-skin",
                  "skinned-node-not-root", "skinned-node-transform", "joint-name-duplicate",
                  "joint-unnamed", "skin-attributes-unpaired", "skin-attributes-format",
                  "skin-attributes-count", "skin-attributes-invalid", "joints-out-of-range",
                  "weights-negative", "weights-not-normalized", "weights-duplicate-joint",
                  "joints-zero-weight", "joint-unweighted", "skin-joints-empty",
                  "skin-joints-undefined", "skin-attributes-gap")
DATA_RULES = ("data-not-finite", "indices-out-of-range", "bounds-min-mismatch",
              "bounds-max-mismatch", "bounds-below-min", "bounds-above-max")
LAYOUT_RULES = ("accessor-normalized-invalid", "accessor-stride-too-small",
                "accessor-offset-unaligned", "accessor-total-offset-unaligned", "accessor-too-long",
                "view-too-long", "skin-attributes-unaligned", "skin-attributes-unstrided",
                "accessor-usage-conflict",
                "view-usage-conflict")
ANIMATION_RULES = ("anim-data-strided", "anim-times-no-bounds", "anim-times-format",
                   "anim-times-negative", "anim-times-not-increasing", "anim-rotation-not-unit",
                   "anim-values-not-finite", "anim-duplicate-target", "anim-target-matrix",
                   "anim-weights-no-morphs", "anim-target-skinned-node", "anim-output-format",
                   "anim-output-count", "anim-cubic-one-key", "anim-target-missing",
                   "anim-target-invalid", "anim-target-type", "anim-structure-empty",
                   "anim-property-undefined", "anim-reference-missing", "anim-reference-invalid",
                   "anim-reference-type", "anim-interpolation-unknown", "anim-path-unknown")
# skellod's own advice on naming and stray joints: glTF allows both and nothing deforms
# differently, so --strict leaves them warnings (a file the validator passes is not failed
# for them); --ignore leaves them out.
STYLE_RULES = ("joint-unnamed", "joint-unweighted")
# The codes `build` reports as warnings: it repairs them in its outputs, except no-common-root,
# which only a new node hierarchy could repair, and anim-path-unknown, a channel skellod does not
# play but an engine may: both are carried over.
BUILD_WARNS = ("ibm-count", "ibm-strided", "ibm-not-affine", "no-common-root", *NODE_RULES,
               "skin-node-without-mesh", "skin-mesh-not-skinned", "weights-not-normalized",
               "weights-duplicate-joint",
               "anim-data-strided", "anim-times-no-bounds", "anim-target-matrix",
               "anim-weights-no-morphs", "accessor-offset-unaligned", "accessor-total-offset-unaligned",
               "skin-attributes-unaligned", "skin-attributes-unstrided", "view-usage-conflict",
               "anim-structure-empty", "anim-property-undefined", "anim-path-unknown")


def severity(code: str) -> str:
    return RULES[code][0]


def khronos(code: str) -> str | None:
    return RULES[code][1]
