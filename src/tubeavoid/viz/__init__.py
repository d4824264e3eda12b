"""Figures: the only package that imports matplotlib (lazily, Agg canvas, no pyplot state).

- :mod:`tubeavoid.viz.series`: the data behind each figure (numpy only, testable).
- :mod:`tubeavoid.viz.style`: what every figure shares (resolution, colours, saving).
- :mod:`tubeavoid.viz.scene`: world-frame pictures (trajectories, views, tube construction).
- :mod:`tubeavoid.viz.figures`: time histories (attitude, speed, separation, Kalman, clusters).
- :mod:`tubeavoid.viz.campaign_plots`: a campaign's and a sweep's figures.
- :mod:`tubeavoid.viz.animation`: an optional GIF of a run.

Nothing is imported here, so that ``import tubeavoid.viz`` stays light.
"""
