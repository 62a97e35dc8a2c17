"""Operations over flat skeleton and mesh arrays, one per module, each with its options beside it."""
