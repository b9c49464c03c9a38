"""The method (Narain, Golas & Lin 2010): grid, transfers, the pressure, friction and density-correction
QPs and their solvers, rigid bodies and colliders, composed in ``step``. No disk, no TOML, no
optional dependencies. Empty on purpose: importing a submodule loads only what it needs."""
