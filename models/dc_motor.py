"""DC motor driving a geared load.

    voltage (Se) -> 1_elec: armature_R (R), armature_L (I) -> GY (motor constant)
                 -> 1_rotor: rotor (I) -> TF (gear) -> 1_load: load (I), friction (R)

The gear couples the rotor and load inertias rigidly, so the load inertia is in derivative causality: the
compiler eliminates it (the rotor then carries J_rotor + J_load / n^2 with the gear's flow ratio n = 1/ratio).
"""

from bondgraph import GY, TF, BondGraph, I, One, R, Se, step


def build(V=12.0, R_a=1.0, L_a=0.5e-3, K_m=0.05, J_rotor=1e-5, ratio=10.0, J_load=1e-3, b_load=1e-3):
    g = BondGraph("dc_motor")
    V, R_a, L_a, K_m, J_rotor, ratio, J_load, b_load = g.parameters_from(
        V=V, R_a=R_a, L_a=L_a, K_m=K_m, J_rotor=J_rotor, ratio=ratio, J_load=J_load, b_load=b_load)
    g.add(Se("voltage", effort=V * step(0)))
    g.add(One("electrical"))
    g.add(R("armature_R", r=R_a))
    g.add(I("armature_L", mass=L_a))
    g.add(GY("motor", K_m))  # torque = K_m * current, back-emf = K_m * speed
    g.add(One("rotor_speed"))
    g.add(I("rotor", mass=J_rotor))
    g.add(TF("gear", 1 / ratio))  # load speed = rotor speed / ratio
    g.add(One("load_speed"))
    g.add(I("load", mass=J_load))
    g.add(R("friction", r=b_load))
    g.chain("voltage", "electrical", "motor", "rotor_speed", "gear", "load_speed")
    g.connect("electrical", "armature_R")
    g.connect("electrical", "armature_L")
    g.connect("rotor_speed", "rotor")
    g.connect("load_speed", "load")
    g.connect("load_speed", "friction")
    return g


SCENE = {"t_end": 2.0, "method": "Radau", "rtol": 1e-8, "atol": 1e-10, "plot": ["armature_L.p", "rotor.p"]}
