"""Case 1 of the paper (models/sphere_drop.py) as half a scene: the block's half y <= 0.02 m, with the
sphere held to its middle plane (``sphere_on_block(mirror=True)``).

Case 1's resting sphere is unstable to rolling sideways off that plane (docs/benchmarks/rest_stability.md),
so the whole scene stays symmetric only under integrators that keep the symmetry to the last bit (RK45 and
RKC do; RosenbrockW's sparse LU does not). Half the scene holds it exactly, whatever the integrator, with
about half the states. Its states equal the whole scene's on the symmetric trajectory (tested); every
parameter is the whole scene's (mass: the whole sphere's 2 kg).
"""

from bondgraph.scenes import sphere_on_block

from sphere_drop import C_N, K_M, K_N, TAU_M


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, height=0.08, k_n=K_N,
          c_n=C_N, contact_exponent=1.5, k_m=K_M, tau_m=TAU_M, mu=0.5, k_t=2e4, eta=1.0, lumped=True):
    return sphere_on_block("sphere_drop_mirror", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha,
                           beta=beta, lumped=lumped, start=(0.1, 0.02, height), k_n=k_n, c_n=c_n,
                           contact_exponent=contact_exponent, k_m=k_m, tau_m=tau_m, mu=mu, k_t=k_t, eta=eta,
                           mirror=True)


# The defaults on each rhs from docs/benchmarks/work_precision.md, the fastest run within half the 0.1 mm
# bound: on the numpy rhs RosenbrockW (atol on the states as they are, scale_atol False), on the C kernel
# AutoRKC (RKC through the bounces, RosenbrockW at rest; max_step bounds its RKC steps)
SCENE = {"t_end": 3.0, "method": "RosenbrockW", "rtol": 5e-4, "atol": 5e-7, "scale_atol": False,
         "accuracy": "CM height within 0.1 mm of the reference over 3 s (measured: 0.045 mm; "
                     "docs/benchmarks/work_precision.md)",
         "c_kernel": {"method": "AutoRKC", "rtol": 1e-2, "atol": 1e-5, "max_step": 2e-4,
                      "accuracy": "CM height within 0.1 mm of the reference over 3 s (measured on the C kernel: "
                                  "0.025 mm; docs/benchmarks/work_precision.md)"},
         "plot": ["ball.position.x[2]"]}
