"""Case 2 of the paper: the sphere is released 0.01 m above the block, pushed along x, bounces, rolls, and is
stopped by PD controllers that engage at 1.5 s (its section 4, Figs. 5-7).

Block, sphere, contact law and friction are those of Case 1 (models/sphere_drop.py, where each choice is
explained). Added for this scene only:

* a push of 5 N along x (the paper's value) from t = 0 for ``push_duration`` seconds; the paper says only
  "a short duration". It is the one free number that sets the rolled distance, so it is chosen so that the
  CM has moved the paper's 0.1511 m along x when the controllers engage.
* PD controllers on x and y translation and on rotation from t = 1.5 s (the paper's time). They hold the
  sphere where it is at 1.5 s: gains kp = 200 N/m, kd = 40 N s/m (critically damped for 2 kg, natural
  frequency 10 rad/s) and kp_rot = 0.128 N m/rad, kd_rot = 0.0128 N m s/rad (the same for the sphere's
  3.2e-4 kg m^2 at 20 rad/s), so the sphere is at rest about 0.5-1 s later (the paper: by about 2.5 s).
* The start: CM at x = 0.02 m (one radius from the block's end), y = 0.02 m, z = 0.06 m (0.01 m above the
  block's top), so that a roll of 0.15 m ends on the block.
"""

from bondgraph.scenes import Controllers, Push, sphere_on_block

from sphere_drop import (CONTACT_DAMPING, CONTACT_STIFFNESS, RELAXATION_STIFFNESS,  # same material and contact
                         RELAXATION_TIME)


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=100.0, beta=1e-4, x0=0.02,
          height=0.01, push_force=5.0, push_duration=0.111, pd_start=1.5, contact_stiffness=CONTACT_STIFFNESS,
          contact_damping=CONTACT_DAMPING, contact_exponent=1.5, relaxation_stiffness=RELAXATION_STIFFNESS,
          relaxation_time=RELAXATION_TIME, friction=0.5, stick_stiffness=2e4,
          slip_viscosity=1.0, lumped=True):
    return sphere_on_block("sphere_roll", divisions=(nx, ny, nz), E=E, rho=rho, nu=nu, alpha=alpha, beta=beta,
                           lumped=lumped, start=(x0, 0.02, 0.03 + 0.02 + height),
                           contact_stiffness=contact_stiffness, contact_damping=contact_damping,
                           contact_exponent=contact_exponent, relaxation_stiffness=relaxation_stiffness,
                           relaxation_time=relaxation_time, friction=friction, stick_stiffness=stick_stiffness,
                           slip_viscosity=slip_viscosity,
                           push=Push(force=(push_force, 0.0, 0.0), start=0.0, duration=push_duration),
                           controllers=Controllers(start=pd_start, kp=200.0, kd=40.0, kp_rot=0.128,
                                                   kd_rot=0.0128))


# Defaults from docs/benchmarks/work_precision.md: the fastest run there with the CM position within 0.1 mm of
# the reference over 4 s: RosenbrockW at 3e-5 (0.0051 mm, 84 CPU s; at 1e-4 0.108 mm, just outside; RK45 at
# 1e-5: 0.022 mm, 163 s; DOP853 at 1e-6: 0.0058 mm, 145 s). Unlike
# Case 1 this scene has no unstable rest: the PD controllers hold the sphere from 1.5 s. No step bound: the
# implicit steps meet the contact through their error estimate.
SCENE = {"t_end": 4.0, "method": "RosenbrockW", "rtol": 3e-5, "atol": 3e-8,
         "accuracy": "CM position within 0.1 mm of the reference over 4 s (measured: 0.0051 mm; "
                     "docs/benchmarks/work_precision.md)",
         "plot": ["ball.position.x[0]", "ball.position.x[2]"]}
