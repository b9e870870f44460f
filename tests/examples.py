"""Small example files shared by the tests (pytest puts tests/ on sys.path)."""


def params_dict() -> dict:
    """A minimal fricjax.params/1 dict of a three-node joint (the fields docs/identify.md lists);
    a new dict each call."""
    return {
        "format": "fricjax.params/1",
        "kind": "revolute",
        "units": {"position": "rad", "effort": "N m"},
        "inertia": 0.01,
        "bias": 0.001,
        "stribeck": {
            "fc_pos": 0.042,
            "fc_neg": 0.041,
            "fs_pos": 0.067,
            "fs_neg": 0.066,
            "vs": 0.02,
            "delta": 2.0,
            "fv": 0.02,
        },
        "sigma0": 1e4,
        "fuzzy": {
            "nodes": [-0.1, 0.0, 0.1],
            "alpha": [-1.5e4, 0.0, -1.4e4],
            "levels": [0.066, None, 0.07],
            "sigma0": 1e4,
            "d0": 0.02,
            "membership": "triangular",
        },
        "uncertainty": {"dsigma0": 500.0, "dd0": 0.005, "method": "test"},
        "steady_state": {"velocity": [-0.1, 0.0, 0.1], "friction": [-0.07, 0.0, 0.07]},
    }
