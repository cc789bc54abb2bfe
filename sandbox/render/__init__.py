"""Offscreen rendering in Taichi kernels: camera, rasterizer, shading, HUD and video."""
