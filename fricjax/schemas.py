"""The schemas of every fricjax JSON file, as pure data (no imports, no functions).

:mod:`fricjax.formats` reads and writes through them; :mod:`fricjax.plainjson` loads both by
path, without the package or JAX. A rule is a string (``"num"``, ``"vec"``, ``"mat"``,
``"gains:KIND"``, ...) or a nested object (``{"fields": ..., "optional": ...}``, ``{"each":
...}``, ``{"values": ...}``, ``{"enum": ...}``), as :func:`fricjax.formats.check` documents; an
entry of :data:`SCHEMAS` names its tag, what writes it (``by``), its name in messages
(``what``), the one fix a message ends with, the error class by name, and its schema
(docs/formats.md). :data:`GAINS` is the gains block of each controller kind; the registry of
controller kinds (:mod:`fricjax.controllers.registry`) adds a new kind's here.
"""

STRIBECK_KEYS = ("fc_pos", "fc_neg", "fs_pos", "fs_neg", "vs", "delta", "fv")
#: The identified levels are magnitudes (>= 0); the Stribeck velocity and exponent are > 0.
STRIBECK_RULES = {
    **{k: "nonneg" for k in ("fc_pos", "fc_neg", "fs_pos", "fs_neg", "fv")},
    "vs": "pos",
    "delta": "pos",
}
FUZZY = {
    "fields": {"nodes": "vec", "alpha": "vec", "sigma0": "num", "d0": "num"},
    "optional": {"levels": "vecn", "membership": "any", "width": "num"},
    "same_length": ("nodes", "alpha"),
}
#: The load feed-forward of a gains block (``"ff_load"``, fricjax.controllers.load_ff) [N m].
LOAD_FF = {"fields": {"sin": "vec", "cos": "vec"}, "same_length": ("sin", "cos"), "closed": True}
#: The gains block of each controller ``"kind"`` (docs/formats.md, "Gains"); ``"feedback"``: the
#: two gains the sampled model's ``K = -(f_0, f_1)`` sets (plainjson's check of ``sampled.K``).
GAINS = {
    "pd": {
        "fields": {"kp": "num", "kd": "num"},
        "optional": {"ff_inertia": "num", "ff_viscous": "num", "ff_load": LOAD_FF},
        "feedback": ("kp", "kd"),
    },
    "dob": {
        "fields": {"kp": "num", "kd": "num", "inertia": "num", "fv": "num", "cutoff": "num"},
        "optional": {
            **{"ff_inertia": "num", "delay": "num", "ff_viscous": "num", "order": "int"},
            "ff_load": LOAD_FF,
            "observer_ff": {"enum": ("measured", "reference")},
        },
        "feedback": ("kp", "kd"),
    },
    "proposed": {
        "fields": {
            **{k: "num" for k in ("k_p", "k_d", "k_z", "lambda")},
            **{k: "vec" for k in ("l", "kappa", "kappa_prime")},
            "fuzzy": FUZZY,
        },
        "optional": {"ff_inertia": "num", "reading": "str", "order": "int", "ff_load": LOAD_FF},
        "feedback": ("k_p", "k_d"),
    },
    "fuzzy_ff": {
        "fields": {
            **{k: "num" for k in ("k_p", "k_d", "cutoff", "inertia", "theta")},
            "fuzzy": FUZZY,
        },
        "optional": {
            **{k: "num" for k in ("ff_inertia", "delay", "gamma", "theta_min", "theta_max")},
            **{"f_scale": "num", "lead": "num", "order": "int"},
            "ff_load": LOAD_FF,
        },
        "feedback": ("k_p", "k_d"),
    },
}
DRIVE = {
    "fields": {},
    "optional": {
        "format": "str",
        "kind": {"enum": ("revolute", "prismatic")},
        **{
            k: "num"
            for k in (
                "effort_limit",
                "dt",
                "delay",
                "encoder_step",
                "velocity_cutoff",
                "effort_noise",
                "current_lag",
            )
        },
        "compliant": "bool",
        "units": "obj",
        "assumed": "list",
    },
    "closed": True,
}
PARAMS = {
    "fields": {
        "inertia": "pos",
        "bias": "num",
        "stribeck": {"fields": STRIBECK_RULES},
        "sigma0": "pos",
        "fuzzy": FUZZY,
    },
    "optional": {
        "format": "str",
        "kind": "str",
        "units": "obj",
        "uncertainty": {"fields": {}, "optional": {"dsigma0": "num", "dd0": "num"}, "null": True},
        "steady_state": {"fields": {}, "optional": {"velocity": "vecn", "friction": "vecn"}},
        "drive": "obj",
        "reference": "obj",
        "motion": "obj",
        # the position-dependent load (files written before it have none: no load)
        "load": {
            "fields": {"order": "int", "sin": "list", "cos": "list"},
            "optional": {
                "model": {"enum": ("none", "gravity", "fourier")},
                "mgl": "num",
                "q0": "num",
                "chosen_by": "str",
                "heldout_rmse": "obj",
            },
        },
    },
}
#: The fields of a continuous certificate (``fricjax.design.lmi.controller_json``).
CERTIFICATE = ("K", "P", "gamma", "vertices")
VERTEX = {
    "fields": {"A": "mat", "B1": "mat", "B2": "mat", "C1": "mat"},
    "optional": {"D2": "mat", "D1": "mat"},
}
SAMPLED = {"fields": {}, "optional": {"dt": "num", "vertices": "list", "P": "any", "K": "?matn"}}
#: The fields of a sampled certificate (the ``"sampled"`` block, :mod:`fricjax.design.lmi_sampled`).
SAMPLED_CERTIFICATE = ("vertices", "P", "dt")
_GAINS_BLOCKS = {"pd": "gains:pd", "dob": "gains:dob"}
CONTROLLER = {
    "fields": {},
    "optional": {
        "format": "str",
        "controller": "?gains",
        **_GAINS_BLOCKS,
        "K": "?matn",
        "P": "?matn",
        "gamma": "?num",
        "max_pole": "?num",
        "gain_bound": "?num",
        "gain_max": "?vec",
        "status": "str",
        "verified": "bool",
        "vertices": {"each": VERTEX, "min": 1},
        "sampled": SAMPLED,
        "model": "obj",
        "plant": PARAMS,
    },
}
TUNED = {
    "fields": {"controller": "gains"},
    "optional": {
        "format": "str",
        **_GAINS_BLOCKS,
        **{k: "num" for k in ("rms_initial", "rms_final", "cost_initial", "cost_final")},
        "x": "vec",
        "history": {"each": "obj"},
        "plant": PARAMS,
        "certificate": "obj",  # tune --certificate common (tune.tuner._certificate_block)
    },
}

#: kind -> ``by`` (what writes it), ``tag`` (None: not tagged), ``tag_required`` (else a file
#: without one is accepted: written before the kind had a tag), ``what`` (its name in
#: messages), ``fix``, ``error`` (the class raised) and ``schema``.
#: ``design.json`` of ``fricjax design`` (fricjax.design_chain): the rules, one entry per kind
#: (its files, synthesis, tuning, certificate, held-out figures), the ranking and the limits.
DESIGN_KIND = {
    "fields": {
        "status": {"enum": ("pending", "synthesized", "infeasible", "tuned", "not_certified")}
    },
    "optional": {
        "controller": "str",
        "tuned": "str",
        "certified": "str",
        "reason": "str",
        "synthesis": "obj",
        "tune": "obj",
        "nearest_feasible": "?obj",
        "certificate": {
            "fields": {"kind": "?str", "largest_vertex_radius": "?num", "n_vertices": "int"},
            "optional": {"nodes": "vec", "excluded_nodes": "vec"},
        },
        "heldout": {
            "fields": {
                k: "num"
                for k in (
                    "rms_median",
                    "rms_p95",
                    "chatter_p95",
                    "chatter_margin",
                    "chatter_over_bound",
                    "saturated_fraction",
                    "diverged_fraction",
                )
            },  # fmt: skip
            "optional": {"saturated_periods_median": "?num"},
        },
    },
}
DESIGN = {
    "fields": {
        "joint": "str",
        "rules": {
            "fields": {"chatter_bound": "num", "box": {"values": "num"}, "reference": "str"},
            "optional": {"reference_duration": "num", "dt": "num"},
        },
        "settings": "obj",
        "kinds": {"values": DESIGN_KIND},
        "stages": {"each": "str"},
    },
    "optional": {
        "format": "str",
        "kind_of_joint": "str",
        "ranking": {"each": "str"},
        "heldout": "obj",
        "p_best_beats_dob": "?num",
        "p_best_beats_dob_ci95": "?vec",
        "p_beats_dob": {"values": "num"},
        "p_beats_dob_ci95": {"values": "vec"},
        "limits": {
            "fields": {"controller": "str", "rms": "num", "switched_off": "obj", "limit": "?str"}
        },
        "seconds": "num",
    },
}

SCHEMAS = {
    "params": {
        "by": "fricjax identify",
        "tag": "fricjax.params/1",
        "tag_required": True,
        "what": "params",
        "fix": "re-run fricjax identify",
        "schema": PARAMS,
    },
    "controller": {
        "by": "fricjax synthesize",
        "tag": "fricjax.controller/1",
        "what": "controller",
        "fix": "regenerate the file with fricjax synthesize",
        "schema": CONTROLLER,
    },
    "tuned": {
        "by": "fricjax tune",
        "tag": "fricjax.tuned/1",
        "tag_required": True,
        "what": "tuned",
        "fix": "re-run fricjax tune",
        "schema": TUNED,
    },
    "tuned_gains": {
        "by": "fricjax demo --retune",
        "tag": "fricjax.tuned_gains/1",
        "what": "tuned gains",
        "fix": "run `fricjax demo --retune`",
        "schema": {
            "fields": {"gains": {"values": "gains"}},
            "optional": {"format": "str", "about": "str", "settings": "obj", "score": "obj"},
        },
    },
    "tuned_v2": {
        "by": "fricjax demo --retune",
        "tag": "fricjax.tuned_v2/1",
        "what": "tuned v2 gains",
        "fix": "run `fricjax demo --retune`",
        "schema": {
            "fields": {
                "settings": "obj",
                "chatter_bound": "num",
                "controllers": {"values": {"fields": {"nominal": "gains", "robust": "gains"}}},
            },
            "optional": {"format": "str", "train_chatter_bound": "num", "heldout": "obj"},
        },
    },
    "controllers": {
        "by": "fricjax demo",
        "tag": "fricjax.controllers/1",
        "what": "controllers",
        "fix": "see docs/formats.md",
        "schema": {"fields": {"controllers": {"values": "gains"}}, "optional": {"about": "str"}},
    },
    "sweep_summary": {
        "by": "fricjax sweep",
        "tag": "fricjax.sweep_summary/1",
        "what": "summary",
        "fix": "re-run fricjax sweep",
        "schema": {
            "fields": {
                "controllers": {"values": "obj"},
                "n_samples": "int",
                "chatter_bound": "num",
            },
            "optional": {"format": "str", "spec": "obj", "timing": "obj", "p_beats_dob": "obj"},
        },
    },
    "checkpoint": {
        "by": "fricjax tune --checkpoint",
        "tag": "fricjax.checkpoint/1",
        "what": "checkpoint",
        "fix": "delete it, or run without --resume",
        "error": "CheckpointError",
        "schema": {
            "fields": {
                "problem": "str",
                "iteration": "int",
                "x": "mat",
                "cost": "vecn",
                "grad": "numsn",
                "hess": "numsn",
                "rms": "vecn",
                "radius": "vecn",
                "done": "list",
                "history": {"each": "obj"},
                "runs": "int",
                "model_runs": "int",
                "cert": "int",
                "seconds": "num",
            },
            "optional": {"format": "str"},
        },
    },
    "drive": {
        "by": "fricjax identify or by hand (docs/formats.md)",
        "tag": "fricjax.drive/1",
        "what": "drive",
        "fix": "fix drive.json (docs/formats.md)",
        "schema": DRIVE,
    },
    "demo_results": {
        "by": "fricjax demo",
        "tag": "fricjax.demo_results/1",
        "what": "results",
        "fix": "re-run fricjax demo",
        "schema": {"fields": {"rms": {"values": "?num"}, "chatter": "obj", "ratios": "obj"}},
    },
    "design": {
        "by": "fricjax design",
        "tag": "fricjax.design/1",
        "tag_required": True,
        "what": "design",
        "fix": "re-run fricjax design",
        "schema": DESIGN,
    },
    "gains": {
        "by": "fricjax.controllers.gains_to_dict",
        "tag": None,
        "what": "gains",
        "fix": "see docs/formats.md",
        "schema": "gains",
    },
}
#: tag -> kind.
