"""All Warp kernels and functions of grainwarp, one module per stage."""
