"""The bouncing ball of bouncing_ball.py that comes to rest: its bounces no longer accumulate at a Zeno point.

    gravity (Se) --> 1 (ball's velocity) --> ball (I)
                                         --> 1 (floor, switched)

An impact is an event of the ball: its momentum jumps to -e p. The floor is a switched 1-junction with one
bond. In flight it is on and carries no force. It goes off (rest) at an impact slower than v_rest: it then holds
the ball's velocity at zero, the ball is in derivative causality, and the floor carries its weight. Entering
rest takes the ball's last kinetic energy. (The floor's guard asks for a ball moving down: just after an
impact's jump the ball is at the ground moving up, and must fly.)

Closed form: the k-th impact is at sqrt(2 h0 / g) (1 + 2 (e + ... + e^(k-1))), at speed e^(k-1) sqrt(2 g h0).
The ball rests from the first impact slower than v_rest. The floor would lift off only if the weight pulled up.

The floor's guard holds only while the ball is below the ground and slower than v_rest, a window of a few ms
at the last impact. Free fall is a polynomial that RK45 follows exactly, so its steps outgrow that window:
max_step keeps them shorter (a guard is read at each step's end and at three points inside it).
"""

from bondgraph import I, BondGraph, One, Se, effort, state


def build(m=0.5, g=9.81, e=0.8, h0=1.0, v_rest=0.5):
    gr = BondGraph("bouncing_ball_rest")
    m, g, e, v_rest = gr.parameters_from(m=m, g=g, e=e, v_rest=v_rest)
    gr.require(e, ">=", "restitution e must be in [0, 1]")
    gr.require(1 - e, ">=", "restitution e must be in [0, 1]")
    gr.require(v_rest, ">", "v_rest must be positive")
    gr.add(Se("gravity", effort=-m * g))
    gr.add(One("velocity"))
    gr.add(I("ball", mass=m))
    gr.add(One("floor"))
    gr.connect("gravity", "velocity")
    gr.connect("velocity", "ball")
    gr.connect("velocity", "floor")
    gr.kinematic_state("height", h0, state("ball") / m)
    gr.event("impact", "ball", guard=(state("height") <= 0) & (state("ball") < -m * v_rest),
             jump={"ball": -e * state("ball")})
    gr.switch("floor", off=(state("height") <= 0) & (state("ball") >= -m * v_rest) & (state("ball") <= 0),
              on=effort("velocity->floor") >= 0)
    gr.output("mechanical energy", state("ball") ** 2 / (2 * m) + m * g * state("height"))
    gr.output("floor force", -effort("velocity->floor"))
    return gr


SCENE = {"t_end": 4.0, "method": "RK45", "rtol": 1e-10, "atol": 1e-12, "max_step": 1e-3, "plot": ["height.x", "ball.p"]}
