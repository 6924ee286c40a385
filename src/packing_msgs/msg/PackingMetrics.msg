# Metrics of a finished packing episode (the paper's compactness C, pyramidality P
# and stability S, each in [0, 1], and the objective J = alpha C + beta P + gamma S).

float64 compactness    # packed volume / (box area x highest point)
float64 pyramidality   # packed volume / volume under the box heightmap
float64 stability      # fraction of placements that settled stable
float64 objective      # J = alpha C + beta P + gamma S
float64 latency        # s, mean planning time per placed object
uint32 packed          # number of objects packed inside the box
