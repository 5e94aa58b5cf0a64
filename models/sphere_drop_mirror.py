"""Case 1 of the paper (models/sphere_drop.py) as half a scene: the block's half y <= 0.02 m, with the
sphere held to its middle plane (``sphere_on_block(mirror=True)``).

Why: Case 1 is symmetric about the block's middle plane y = 0.02 m, and its resting sphere is unstable to
rolling sideways off that plane (docs/benchmarks/rest_stability.md: a drop 1 nm off it leaves the
symmetric trajectory's CM height by 0.01 mm at 1.22 s). The whole scene stays on the symmetric trajectory
only while an integrator keeps the symmetry to the last bit; explicit methods do, a method with a sparse LU
does not. Half the scene holds the symmetry exactly, has about half the states, and so can be integrated
with RosenbrockW over 3 s. Its states equal the whole scene's on the symmetric trajectory (tested), and
every parameter is the whole scene's (a mass of 2 kg is the whole sphere's; half of it is modelled here).
"""

from bondgraph.scenes import sphere_on_block

from sphere_drop import CONTACT_DAMPING, CONTACT_STIFFNESS, RELAXATION_STIFFNESS, RELAXATION_TIME


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, height=0.08,
          contact_stiffness=CONTACT_STIFFNESS, contact_damping=CONTACT_DAMPING, contact_exponent=1.5,
          relaxation_stiffness=RELAXATION_STIFFNESS, relaxation_time=RELAXATION_TIME, friction=0.5,
          stick_stiffness=2e4, slip_viscosity=1.0, lumped=True):
    return sphere_on_block("sphere_drop_mirror", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha,
                           beta=beta, lumped=lumped, start=(0.1, 0.02, height), contact_stiffness=contact_stiffness,
                           contact_damping=contact_damping, contact_exponent=contact_exponent,
                           relaxation_stiffness=relaxation_stiffness, relaxation_time=relaxation_time,
                           friction=friction, stick_stiffness=stick_stiffness, slip_viscosity=slip_viscosity,
                           mirror=True)


# Defaults from docs/benchmarks/work_precision.md: the fastest run there with the CM height within 0.1 mm of
# the reference over 3 s (RosenbrockW at 7e-4: 0.084 mm, 7.7 CPU s; at 5e-4 0.030 mm in 8.3 s; at 1e-3 0.203 mm,
# outside; RK45 at 1e-5 takes 72 s).
SCENE = {"t_end": 3.0, "method": "RosenbrockW", "rtol": 7e-4, "atol": 7e-7,
         "accuracy": "CM height within 0.1 mm of the reference over 3 s (measured: 0.084 mm; "
                     "docs/benchmarks/work_precision.md)",
         "plot": ["ball.position.x[2]"]}
