"""A ball bouncing on rigid ground with a restitution law: the simplest switched bond graph.

    gravity (Se) --> 1 (ball's velocity) --> ball (I);   height: a kinematic state, dh/dt = p / m

In flight the ball falls freely. The impact is an event of the ball: when the height reaches zero while the
ball moves down (h <= 0 & p < 0) its momentum jumps to -e p, and (1 - e^2) of its kinetic energy is lost. From
rest at h0: the k-th apex is e^(2k) h0, the first impact at sqrt(2 h0 / g), the k-th flight lasts
2 e^k sqrt(2 h0 / g); the bounces accumulate at t = sqrt(2 h0 / g) (1 + e) / (1 - e) (4.06 s here), where
a run ends with one line saying so (the resting mode after it needs a switched junction, not modelled yet).
"""

from bondgraph import BondGraph, I, One, Se, state


def build(m=0.5, g=9.81, e=0.8, h0=1.0):
    gr = BondGraph("bouncing_ball")
    m, g, e = gr.parameters_from(m=m, g=g, e=e)
    gr.require(e, ">=", "restitution e must be in [0, 1]")
    gr.require(1 - e, ">=", "restitution e must be in [0, 1]")
    gr.add(Se("gravity", effort=-m * g))
    gr.add(One("velocity"))
    gr.add(I("ball", mass=m))
    gr.connect("gravity", "velocity")
    gr.connect("velocity", "ball")
    gr.kinematic_state("height", h0, state("ball") / m)
    gr.event("impact", "ball", guard=(state("height") <= 0) & (state("ball") < 0),
             jump={"ball": -e * state("ball")})
    gr.output("mechanical energy", state("ball") ** 2 / (2 * m) + m * g * state("height"))
    return gr


SCENE = {"t_end": 1.8, "method": "RK45", "rtol": 1e-10, "atol": 1e-12, "plot": ["height.x", "ball.p"]}
