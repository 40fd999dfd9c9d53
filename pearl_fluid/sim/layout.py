"""Constants shared by the solver's stages: the per-environment parameter table, fault flags,
boundary codes and the ball's skin.

``prm[e, P_*]`` holds env e's runtime parameters in float32 SI units (``Solver._encode`` fills
it); the table is ``N_PRM`` columns wide in 2D and ``N_PRM_3D`` in 3D, where the columns after
``N_PRM`` hold what only 3D has.
"""

# Columns of the per-environment parameter table ``prm`` (float32, SI units).
P_GX, P_GY = 0, 1  # gravity, m/s^2
P_BULK = 2  # water bulk modulus K = rho0 c^2, Pa
P_VISC = 3  # water dynamic viscosity, Pa*s
P_JMU, P_JLAM = 4, 5  # jelly Lame parameters, Pa
P_EMIT_MAT = 6  # material code of emitted particles
P_JET = 7  # jet speed, m/s
P_OUTLET = 8  # outlet width (3D: diameter), m
P_TURB_A, P_TURB_T = 9, 10  # turbulence amplitude (-), time scale (s)
P_BETA = 11  # tangential coupling (-)
P_TACC, P_TALPHA = 12, 13  # tube acceleration limits, m/s^2 and rad/s^2
P_TSPEED, P_TOMEGA = 14, 15  # tube velocity limits, m/s and rad/s
P_TXMIN, P_TXMAX = 16, 17  # tube position limits, m
P_TANG = 18  # tube angle limit, rad
P_BFLOOR = 19  # height of the net that catches the ball (water passes), m; 0 = none
N_PRM = 20
P_GZ = 20  # 3D: gravity along z, m/s^2
P_TZMIN, P_TZMAX = 21, 22  # 3D: tube position limits along z, m
N_PRM_3D = 23

# Fault flags of an environment.
FLAG_NONFINITE = 1  # a particle or the ball left the finite numbers
FLAG_CFL = 2  # a particle moved more than one cell in one substep (the state is not trustworthy)

OPEN, WALL, STICKY, BOUNCE = 0, 1, 2, 3
SKIN = 0.3  # ball skin of a 2D disc, in particle spacings (see Stages.__init__)
SKIN_3D = 1.25  # ball skin of a 3D sphere, in particle spacings (docs/sim.md, "Skin")
