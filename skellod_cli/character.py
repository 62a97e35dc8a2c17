"""What every command derives from an input: the document, its skeleton, importances, order."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skellod_cli import config as config_mod
from skellod_cli import sidecar
from skellod_cli import skeleton as skeleton_mod
from skellod_cli.config import Config, LodSpec
from skellod_cli.gltf_io import Document, read
from skellod_cli.ops import importance as importance_mod
from skellod_cli.ops import order as order_mod
from skellod_cli.rules.sidecar import resolve_sidecar
from skellod_cli.sidecar import load_config
from skellod_cli.skeleton import Skeleton


@dataclass
class Character:
    """A read input with its sidecar resolved and its joints sorted."""

    doc: Document
    config: Config
    skeleton: Skeleton
    importance: np.ndarray          # (J,) float64 per input joint
    effective: np.ndarray           # (J,) float64 per input joint
    order: order_mod.Order
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class LodPlan:
    level: int
    bones: int                       # the first `bones` joints of the order
    spec: LodSpec | None             # None for LOD0


def load_character(input_path: Path, importance: Path | None = None,
                   resource_root: Path | None = None, config: Config | None = None,
                   doc: Document | None = None, profile_root: Path | None = None) -> Character:
    """Read the asset (unless `doc` is it, already read) and the sidecar, resolve importances,
    sort the joints. Folder profiles are searched up to `profile_root`."""
    doc = doc if doc is not None else read(input_path, resource_root)
    config = config or load_config(Path(input_path), importance, strict=False, root=profile_root)
    skeleton = skeleton_mod.from_gltf(doc.json, doc.name)
    values = resolve_sidecar(config, skeleton)
    effective = importance_mod.effective(values, skeleton.parents)
    order = order_mod.sort(effective, skeleton.parents)
    notes = []
    if config.path is None:
        notes.append(f"no sidecar ({config_mod.sidecar_for(Path(input_path)).name}) or folder "
                     f"profile ({config_mod.PROFILE}) found: every joint has importance 1, so "
                     "the order is the input's parents-first order; `skellod init` writes one")
    return Character(doc=doc, config=config, skeleton=skeleton, importance=values,
                     effective=effective, order=order, notes=notes)


def plan_lods(ch: Character) -> list[LodPlan]:
    """LOD0 (every joint) and one plan per sidecar LOD, with its bone count resolved."""
    plans = [LodPlan(level=0, bones=len(ch.skeleton), spec=None)]
    for level, spec in enumerate(ch.config.lods, start=1):
        plans.append(LodPlan(level=level, bones=sidecar.bone_count(spec, ch.order, ch.config.file),
                             spec=spec))
    return plans
