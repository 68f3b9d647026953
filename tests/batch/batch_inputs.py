"""Settings shared by the batch tests (a module of its own: ``conftest`` names clash across folders)."""

#: A cut-down pipeline: seconds per capture on 2 cores.
SMALL = ["reconstruct.iterations=10", "reconstruct.fit.init_max_points=800", "reconstruct.fit.shading.model=none",
         "query.heatmap_views=0"]
OBJECTS = ("mug", "hammer", "knife")
