"""Rasterizers for morph: ``torch`` (pure torch, CPU and CUDA) and ``moderngl`` (OpenGL through EGL).

Both only rasterize (triangle id and view depth per pixel centre); barycentrics, interpolation,
antialiasing and shading are the core's (``morph.render``), shared by every renderer.
"""
