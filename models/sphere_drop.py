"""Case 1 of the paper: a rigid sphere dropped onto the silicone-rubber block (its section 4, Fig. 4).

The graph is the paper's Fig. 2, built by ``bondgraph.scenes.sphere_on_block``: gravity -> sphere (rigid body)
-- contact array (one lane per top-face node) -- selection TF -> block (FEM C-, I- and R-fields).

From the paper: the 0.2 x 0.04 x 0.03 m block in 35 x 4 x 3 hex8 bricks, E, rho; the 2 kg sphere of radius
0.02 m dropped from CM height 0.08 m over the block's middle (the frame's origin at the block's bottom corner).
Chosen or calibrated here (how: docs/calibration.md):

* nu: nearly incompressible rubber without hex8 locking; lumped: the row-sum mass, a less stiff ODE.
* alpha, beta: material damping alpha M + beta K, to damp the block's ringing.
* k_n, c_n, contact_exponent: per node a Hertz-like spring k_n g^1.5 and a light Hunt-Crossley damper.
* k_m, tau_m: a one-sided Maxwell branch that dissipates the fast first impact without making the ODE stiff.
* mu, k_t, eta: stick-slip friction (mu of silicone on steel: 0.4-1); without it the resting sphere sits on
  a ridge of nodes. stick_law "spring" (the default): the stick spring in series with the slip element, the
  tangential damper c_t (off: 0) beside them; "kelvin-voigt" (the paper's): spring parallel damper c_t, in
  series with the slip element, a Newton loop per node (run it with the numpy rhs: the C kernel has no Newton).
"""

from bondgraph.scenes import sphere_on_block

K_N = 1.87e5  # N/m^1.5: rest at the paper's 2.42 mm
C_N = 2.0e5  # N s/m^2.5
K_M = 4.8e4  # N/m: first impact at the paper's 7.7 mm
TAU_M = 1e-3  # s: short against an impact, so a roll loses little


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, height=0.08, k_n=K_N,
          c_n=C_N, contact_exponent=1.5, k_m=K_M, tau_m=TAU_M, mu=0.5, k_t=2e4, eta=1.0, c_t=0.0,
          stick_law="spring", lumped=True):
    return sphere_on_block("sphere_drop", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha, beta=beta,
                           lumped=lumped, start=(0.1, 0.02, height), k_n=k_n, c_n=c_n,
                           contact_exponent=contact_exponent, k_m=k_m, tau_m=tau_m, mu=mu, k_t=k_t, eta=eta,
                           c_t=c_t, stick_law=stick_law)


# From docs/benchmarks/work_precision.md: RKC, explicit with many stages where the block's damping is stiff
# (with the C kernel it runs in C). The fastest run within 0.1 mm is RKC at 3e-2 (0.070 mm); 1e-2 costs 3 %
# more for 0.020 mm. Explicit steps keep the symmetric rest, which is unstable to rolling sideways; the step
# bound keeps the free fall from stepping over the contact; atol in physical units.
SCENE = {"t_end": 3.0, "method": "RKC", "rtol": 1e-2, "atol": 1e-5, "max_step": 2e-4,
         "accuracy": "CM height within 0.1 mm of the reference over 3 s (measured: 0.020 mm; "
                     "docs/benchmarks/work_precision.md)",
         "plot": ["ball.position.x[2]"]}
