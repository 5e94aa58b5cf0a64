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
* Lumped (row-sum) mass: the consistent mass makes the surface nodes lighter still and the contact dampers
  stiffer; at this mesh the lowest block frequency differs by 2.8 % (tests/test_fem.py).
* Normal contact per node: k g^1.5 + c g^1.5 dg/dt (a Hertz-like power law with Hunt-Crossley damping,
  never tensile). A linear penalty cannot give both of the paper's numbers: with the FEM block in series
  the static rest at 2.42 mm leaves at most about 0.5 J of elastic work at 7.7 mm, while the fall releases
  m g (0.03 + 0.0077) = 0.74 J. The exponent 1.5 is the Hertz exponent; k = 2.009e5 N/m^1.5 is the value for
  which the quasi-static rest (solved directly, benchmarks/calibration.py) is the paper's 2.42 mm; c is the
  value for which the first impact reaches the paper's 7.7 mm (bisection over simulated drops).
* Material damping alpha M with alpha = 100 1/s (the paper's R-field is a constant times the identity): it
  damps the block's own ringing within about 20 ms and hardly changes the impact.
* Friction mu = 0.5 (silicone on steel is 0.4-1) with a stick spring k_t = 2e4 N/m per node, a slip
  viscosity eta = 1 N s/m and no extra tangential damper. A symmetric drop needs friction: resting on the
  y = 0.02 row of nodes without it is a ball on a ridge.
"""

from bondgraph.scenes import sphere_on_block

#: Calibrated values (see the docstring and benchmarks/calibration.py).
CONTACT_STIFFNESS = 2.0092e5  # N / m^1.5: quasi-static rest at the paper's 2.42 mm
CONTACT_DAMPING = 2.0e5  # N s / m^2.5: first impact at the paper's 7.7 mm


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, height=0.08,
          contact_stiffness=CONTACT_STIFFNESS, contact_damping=CONTACT_DAMPING, contact_exponent=1.5,
          friction=0.5, stick_stiffness=2e4, slip_viscosity=1.0, lumped=True):
    return sphere_on_block("sphere_drop", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha, beta=beta,
                           lumped=lumped, start=(0.1, 0.02, height), contact_stiffness=contact_stiffness,
                           contact_damping=contact_damping, contact_exponent=contact_exponent,
                           friction=friction, stick_stiffness=stick_stiffness, slip_viscosity=slip_viscosity)


SCENE = {"t_end": 3.0, "method": "RK45", "rtol": 1e-6, "atol": 1e-9, "max_step": 2e-4,
         "plot": ["ball.position.x[2]"]}
