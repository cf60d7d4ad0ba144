"""Reports of the physics: the paper's tables, the fan plot and fault plots, plain-text
solution reports, and the comparison with the paper's stated results."""
