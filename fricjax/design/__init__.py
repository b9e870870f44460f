"""The design stack: the loop's models, their polytopes, the certificates and the synthesis.

One package for everything between a joint's parameters and a certified controller, bottom up:

* :mod:`~fricjax.design.loop_model`: the continuous linear model of the loop (paper eq. 13 to 15),
  every node x every box corner;
* :mod:`~fricjax.design.lmi`: the paper's polytopic H-infinity state feedback as LMIs (cvxpy);
* :mod:`~fricjax.design.sampled_model`: the sampled model of the loop the simulator runs (ZOH,
  delay, filter, the controller's discrete states) at one node and one plant;
* :mod:`~fricjax.design.sampled_vertices`: the sampled polytope (nodes x box corners);
* :mod:`~fricjax.design.sampled_certificate`: frozen-vertex stability of a candidate (one batched
  ``eigvals``);
* :mod:`~fricjax.design.common_lyapunov`: one common Lyapunov matrix over the whole polytope;
* :mod:`~fricjax.design.lmi_sampled`: the sampled design (grid search and LMIs) and its
  numpy-checkable certificate;
* :mod:`~fricjax.design.synthesize`: the synthesis behind ``fricjax synthesize``.

The modules are imported where they are used (``from fricjax.design import synthesize``); this
file imports none of them, so reading a controller file does not load cvxpy.
"""
