"""The photographs: render what the camera saw at each capture, and join them into a mosaic.

``render-images`` (render_cli.py) turns a dry run's state log into JPEGs with EXIF and a
sidecar of the true pose; ``stitch-mosaic`` (stitch_cli.py) builds the orthographic
mosaic of the plane of interest. May import ``mission`` and ``scenes``, nothing else of ours.
"""
