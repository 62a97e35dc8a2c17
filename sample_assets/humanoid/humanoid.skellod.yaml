# Bone importances for humanoid.glb (written by scripts/make_humanoid.py).
# Higher means kept longer; a parent is always kept while any of its children is.
skellod: 1
default_importance: 1        # fallback for joints added later; every joint is matched below
importance:
  # trunk: dropping these moves the whole body
  Hips: 100
  Spine: 95
  Spine1: 92
  Spine2: 90
  Chest: 88
  Neck: 77
  Head: 76
  # limbs (patterns cover both sides; exact names above win over patterns)
  "*UpperLeg": 85
  "*LowerLeg": 80
  "*Shoulder": 79
  "*UpperArm": 78
  "*LowerArm": 74
  "*Foot": 60
  "*Hand": 45
  "*Toe": 25
  # the tail and the ponytail fade out towards their tips
  Tail1: 40
  Tail2: 34
  Tail3: 28
  Tail4: 22
  Tail5: 16
  Tail6: 10
  Ponytail1: 14
  Ponytail2: 9
  Ponytail3: 5
  # fingers go first
  "*Thumb*": 8
  "*Index*": 7
  "*Middle*": 6
  "*Ring*": 4
  "*Pinky*": 3
lods:
  # mid distance: trunk, limbs, hands, toes and tail; fingers and ponytail tip fold away
  - bones: 30
    triangles: 0.5
    max_influences: 4
  # far: trunk, head, thighs, shins, shoulders and upper arms only
  - bones: 15
    triangles: 0.25
    max_influences: 2
validate:
  max_bones: 75
  max_influences: 4
