"""morph-body: the ``body`` geometry prior — adult humanoids from MakeHuman data via ``anny``.

``morph_body.prior.BodyPrior`` is the plugin (entry point ``morph.geometry: body``);
``morph_body.sampler`` documents and implements the sampled dataset. Importing this package
does not import anny: only building the prior does.
"""

__all__: list[str] = []
