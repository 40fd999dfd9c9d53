"""Validation of the MLS-MPM solver against experiments and physical laws.

Six checks in 2D, each against an external reference (docs/sim_validation.md explains the
tolerances):

1. Dam break: the surge front z/a against T = t sqrt(2 g / a) of a water column of width a and
   height 2a, against Martin & Moyce (1952), Phil. Trans. R. Soc. A 244:312.
2. Hydrostatics: a still tank settles to p = rho g (H - y), pressure read from the equation of
   state on the particles' volume ratio J; mean compression rho g H / (2 K).
3. Archimedes: a floating ball settles with submerged area fraction = its density ratio.
4. Free jet: a vertical jet of speed v rises to v^2 / (2 g), less a stated loss.
5. Jet on ball: the force on a fixed ball in the jet against the momentum flux rho q v_b, and a
   ball lighter than that lift hovers while a heavier one falls.
6. Inclined jet: a free jet at 60 degrees keeps its centreline on the ballistic parabola up to
   the apex, and its upper edge rises to the apex of a slender incompressible jet, half the
   widened width w / cos a above the centre; the vertical free jet rises to v^2 / (2 g).

In 3D (``SolverConfig(dim=3)``, ``validate_sim.py --dim 3``): hydrostatics and the EOS in a
still tank, Archimedes with floating and fixed spheres, a vertical and a 60 degree jet against
ballistics (and the inclined jet's mass and momentum fluxes against continuity), total
momentum and angular momentum in a zero-gravity collision, the Martin & Moyce front of a
column spanning the channel, mass in closed boxes and bitwise reproducibility on one thread.

Modules (imports point one way, top to bottom):

- ``reference``: the embedded Martin & Moyce (1952) table and the tolerances, with their
  justification.
- ``metrics``: the measurements (front tracking, pressure profile, free-surface level,
  submerged fraction, jet apex and centreline, time-shift fit, momentum balance), plain
  NumPy, tested on synthetic data by ``tests/sim/test_validation_metrics.py``.
- ``scenes``: the CPU solver factory, boundaries and grid presets shared by the scenes;
  ``scene_dam``, ``scene_tank``, ``scene_jet``, ``scene_inclined``: the scene runners (public
  ``pearl_fluid.sim`` API only; Taichi is initialised by the caller, never at import).
- ``checks``: the comparisons of a measured scene with its reference.
- ``report``: the table rows with their verdicts and the ``--write-doc`` block writer;
  ``figures``: the PNGs under ``docs/figures/sim/``.
- 3D: ``scene_3d`` (the tank), ``scene_3d_flow`` (collapse, jets, collision, replay, in one
  channel), ``checks_3d``, ``report_3d``, ``figures_3d``; ``record`` saves and loads the
  measured scenes as plain arrays for the tests, which run the script in a subprocess.

``experiments/validate_sim.py`` is the command line; ``tests/sim/test_validation.py`` runs the
scenes on the coarse test grids. The package uses relative imports only, so it loads both as
``sim_validation`` (the script's directory on ``sys.path``, or the tests' loader) and as
``experiments.sim_validation``.
"""
