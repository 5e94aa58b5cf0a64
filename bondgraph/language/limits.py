"""The compiler's size thresholds, in one place: where a model's size decides the form its code takes.
(The runtime's own, which it may not import from here, are in bondgraph_runtime/limits.py.)"""

#: Above this many operations (sympy's count_ops) in the substituted state equations, the exact Jacobian is
#: a forward-mode program over the causal assignments instead of symbolic entries.
SYMBOLIC_JACOBIAN_MAX_OPS = 1500

#: Scalar systems up to this many states get a dense exact Jacobian, larger ones a sparse one.
DENSE_JACOBIAN_MAX_STATES = 64

#: Program-Jacobian models with more states than this carry their Jacobian's structure in the sidecar (for
#: the runtime's coloured differences).
JACOBIAN_STRUCTURE_MIN_STATES = 250

#: Models up to this many states list their state names in the module (and in `equations --format json`);
#: larger ones name them from the state layout.
LISTED_STATE_NAMES_MAX = 200

#: Square matrices up to this size are tested for the form kron(S, I3) (a 3-D field's mass), so that only S
#: is factorised; larger ones must say so themselves.
KRON3_TEST_MAX_SIZE = 30000

#: A nonlinear algebraic loop's Newton solve in the generated module: converged when every step is at most
#: this relative to the torn variable (the error left is then about its square), failed after this many steps.
NEWTON_RTOL = 1e-12
NEWTON_MAX_STEPS = 50
