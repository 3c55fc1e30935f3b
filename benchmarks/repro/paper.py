"""The paper's numbers (Hohmann et al. 2023, section V) and the experiment's layout: the six solvers,
the n_p offsets of Fig. 8 and its checkpoints."""

from __future__ import annotations

ALGORITHMS = (("nsga3", "NSGA-III"), ("rvea", "RVEA"), ("smsemoa", "SMS-EMOA"))
SOLVERS = tuple(n for _, label in ALGORITHMS for n in (f"H-{label}", label))
ANCP_OFFSETS = (-10, -5, 5, 10)
FIG8_CHECKPOINTS = (1000, 2500, 5000)  # evaluations at which Fig. 8's runs are also compared
NO_NICHE = "H-NSGA-III (no niching)"

# --- the paper's numbers (Hohmann et al. 2023, section V) -------------------------------------------
PAPER_TABLE2 = {  # normalised HV mean, sd; GD mean, sd; IGD mean, sd
    "H-NSGA-III": (0.99, 0.00, 0.034, 0.00, 0.046, 0.10),
    "NSGA-III": (0.23, 0.17, 2.641, 25.10, 2.77, 25.13),
    "H-RVEA": (0.96, 0.10, 0.075, 0.00, 0.109, 0.00),
    "RVEA": (0.05, 0.14, 0.132, 0.00, 0.244, 0.14),
    "H-SMS-EMOA": (0.98, 0.10, 0.031, 0.00, 0.027, 0.00),
    "SMS-EMOA": (0.17, 0.14, 2.628, 25.09, 2.773, 25.12),
}
PAPER_FIG8 = "max 0.96 at offset 0; +10 control points: −4.2 %; −10 control points: −10.4 %"
PAPER_FIG9 = ("niching ends 0.19 higher in mean normalised HV after 5000 evaluations (29 % better) and "
              "needs 2300 fewer evaluations to reach the same HV")
TABLE3_ORDER = ("radio", "risk", "energy", "noise")  # the paper's column order
PAPER_TABLE3 = {  # rows: best radio, risk, energy, noise solution, knee point; columns TABLE3_ORDER, %
    "radio": (0, 212, 32, 22), "risk": (204, 0, 20, 2143), "energy": (210, 0, 0, 3094),
    "noise": (349, 920, 512, 0), "knee": (11, 103, 35, 17),
}
