"""Case 1 of the paper: a rigid sphere dropped onto the silicone-rubber block (its section 4, Fig. 4).

The bond graph is the paper's Fig. 2 (built by ``bondgraph.scenes.sphere_on_block``):

    gravity -> sphere (I mass, I-field inertia, gyroscopic MGY)  -- contact array (one lane per top node) --
    top-face nodes -> selection TF -> block (C-field K, I-field M, R-field alpha M, gravity loads)

Paper values: block 0.2 x 0.04 x 0.03 m in 35 x 4 x 3 hex8 bricks, E = 1.75971 MPa, rho = 1148 kg/m^3;
sphere R = 0.02 m, 2 kg; the inertial frame at the block's bottom corner; dropped from CM height 0.08 m over
the block's middle (x = 0.1, y = 0.02).

Chosen here (the paper does not give them), each calibrated where one of its numbers pins it:

* nu = 0.45: silicone rubber is nearly incompressible; 0.45 is a common FEM value that avoids locking of
  the hex8 bricks (0.49 is a hard case of its own).
* Lumped (row-sum) mass: measured on the first 0.15 s, the consistent mass gives the same first impact
  (7.706 mm with either) at 4.5x the rhs calls (85 700 against 19 200: its lighter surface nodes make the
  ODE stiffer) and 5.6x the wall time; the lowest block frequency differs by 2.8 % (tests/test_fem.py).
* Normal contact per node, a standard linear solid: a spring k g^1.5 (the Hertz exponent) with a light
  Hunt-Crossley damper c g^1.5 dg/dt, and in parallel a one-sided Maxwell branch (spring k_m, relaxation
  time tau) that dissipates when a node is loaded fast; never tensile. Why not the paper's linear
  spring-damper: with the FEM block in series, a law whose rest is at 2.42 mm stores only about 0.5 J of
  elastic work at 7.7 mm (quasi-static solve, `./run.sh bench calibration`), while the fall releases
  m g (0.03 + 0.0077) = 0.74 J; a parallel damper strong enough to dissipate the rest makes the ODE stiff
  (c = 4e6 reaches 7.8 mm at 60 000 rhs calls per 0.1 s, 3.5x those of this law). The Maxwell branch is a
  damper k_m tau whose rate is bounded by 1/tau, so it cannot make the ODE stiff, and with tau = 1 ms a
  slow roll (each node loaded over about 0.2 s) meets little of it: rolling loses about 0.1 m/s^2, against
  0.16 m/s^2 with tau = 10 ms.
  Calibrated on the dynamic drop: k = 1.87e5 N/m^1.5 puts the rest at the paper's 2.42 mm (friction locks
  a little tangential stress in, so the quasi-static 2.009e5 lands 0.05 mm short); k_m = 4.8e4 N/m puts the
  first impact at the paper's 7.7 mm; c = 2e5 N s/m^2.5. The bounces then decay with a restitution of about
  0.7.
* Material damping alpha M + beta K with alpha = 100 1/s (the paper's R-field is a constant times the
  identity) and beta = 1e-4 s (rubber's own viscosity, 3 % of critical at 300 Hz): it damps the block's
  ringing and hardly changes the impact (alpha = 3000 or beta = 3e-4 move it by less than 0.1 mm).
* Friction mu = 0.5 (silicone on steel is 0.4-1) on each node's whole normal force (spring, damper and
  Maxwell branch), with a stick spring k_t = 2e4 N/m per node and a slip viscosity eta = 1 N s/m. No
  tangential damper: beside the stick spring it would act outside the Coulomb limit. A symmetric drop
  needs friction: resting on the y = 0.02 row of nodes without it is a ball on a ridge.
"""

from bondgraph.scenes import sphere_on_block

#: Calibrated values (see the docstring and benchmarks/calibration.py).
CONTACT_STIFFNESS = 1.87e5  # N / m^1.5: rest of the dynamic drop at the paper's 2.42 mm
CONTACT_DAMPING = 2.0e5  # N s / m^2.5: a light Hunt-Crossley damper
RELAXATION_STIFFNESS = 4.8e4  # N / m: the Maxwell branch, first impact at the paper's 7.7 mm
RELAXATION_TIME = 1e-3  # s: short against an impact (about 30 ms), so a roll loses little


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, height=0.08,
          contact_stiffness=CONTACT_STIFFNESS, contact_damping=CONTACT_DAMPING, contact_exponent=1.5,
          relaxation_stiffness=RELAXATION_STIFFNESS, relaxation_time=RELAXATION_TIME, friction=0.5,
          stick_stiffness=2e4, slip_viscosity=1.0, lumped=True):
    return sphere_on_block("sphere_drop", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha, beta=beta,
                           lumped=lumped, start=(0.1, 0.02, height), contact_stiffness=contact_stiffness,
                           contact_damping=contact_damping, contact_exponent=contact_exponent,
                           relaxation_stiffness=relaxation_stiffness, relaxation_time=relaxation_time,
                           friction=friction, stick_stiffness=stick_stiffness, slip_viscosity=slip_viscosity)


# Defaults from docs/benchmarks/work_precision.md: the fastest run there with the CM height within 0.1 mm of
# the reference over 3 s (RK45 at 1e-5: 0.022 mm, 119.0 CPU s; DOP853 at 1e-6: 0.0003 mm, 119.1 CPU s; the two
# swap places between measurements on a shared machine). RosenbrockW is 0.17 mm off at every
# tolerance: the resting sphere is unstable to rolling sideways, and only explicit steps keep the symmetric
# rest (the report measures it). The step bound keeps the free fall from stepping over the contact.
SCENE = {"t_end": 3.0, "method": "RK45", "rtol": 1e-5, "atol": 1e-8, "max_step": 2e-4,
         "accuracy": "CM height within 0.1 mm of the reference over 3 s (measured: 0.022 mm; "
                     "docs/benchmarks/work_precision.md)",
         "plot": ["ball.position.x[2]"]}
