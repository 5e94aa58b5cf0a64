"""Case 2 of the paper: the sphere is released 0.01 m above the block, pushed along x, bounces, rolls, and is
stopped by PD controllers that engage at 1.5 s (its section 4, Figs. 5-7).

Block, sphere, contact and friction are Case 1's (models/sphere_drop.py), stick_law and c_t too. Added for this scene:

* a push of push_force = 5 N (the paper's) along x for push_duration, which the paper leaves open: it sets
  the rolled distance, calibrated to the paper's 0.1511 m at 1.5 s (docs/calibration.md);
* PD controllers on x-y translation and rotation from pd_start = 1.5 s (the paper's), holding the sphere where
  it is then: critically damped at 10 rad/s for the 2 kg sphere and at 20 rad/s for its 3.2e-4 kg m^2;
* the start: CM at x0 = one radius from the block's end, y = 0.02 m, height above the block's top.
"""

from bondgraph.scenes import Controllers, Push, sphere_on_block

from sphere_drop import C_N, K_M, K_N, TAU_M


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, x0=0.02, height=0.01,
          push_force=5.0, push_duration=0.111, pd_start=1.5, k_n=K_N, c_n=C_N, contact_exponent=1.5, k_m=K_M,
          tau_m=TAU_M, mu=0.5, k_t=2e4, eta=1.0, c_t=0.0, stick_law="spring", lumped=True):
    return sphere_on_block("sphere_roll", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha, beta=beta,
                           lumped=lumped, start=(x0, 0.02, 0.03 + 0.02 + height), k_n=k_n, c_n=c_n,
                           contact_exponent=contact_exponent, k_m=k_m, tau_m=tau_m, mu=mu, k_t=k_t, eta=eta,
                           c_t=c_t, stick_law=stick_law,
                           push=Push(force=(push_force, 0.0, 0.0), start=0.0, duration=push_duration),
                           controllers=Controllers(start=pd_start, kp=200.0, kd=40.0, kp_rot=0.128,
                                                   kd_rot=0.0128))


# The fastest run within 0.1 mm of the reference in docs/benchmarks/work_precision.md: RKC with the step bound
# of the drop, atol in physical units (0.045 mm on the C kernel).
SCENE = {"t_end": 4.0, "method": "RKC", "rtol": 3e-4, "atol": 3e-7, "max_step": 2e-4,
         "accuracy": "CM position within 0.1 mm of the reference over 4 s (measured: 0.040 mm; "
                     "docs/benchmarks/work_precision.md)",
         "plot": ["ball.position.x[0]", "ball.position.x[2]"]}
