"""From a recording to the files Blender, Houdini and ParaView read.

One module per target: ``usd`` (an animated USD stage), ``ply`` (a PLY file per frame),
``vtk_xml`` (a ParaView time series), ``obj`` (Wavefront meshes), ``surface`` (triangle meshes
of the fluid's surface, pysplashsurf) and ``render`` (movies and pictures, VTK off-screen).
``frames`` holds what they share: frame selection, particle arrays, safe output files.
"""
