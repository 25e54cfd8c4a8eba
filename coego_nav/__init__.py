"""Co-Ego navigation: frames, geometry and (later) costmap, APF, reactive branch and arbiter.

Importing this package pulls in numpy only; hardware SDKs and heavy libraries are imported
inside the back-ends that need them.
"""
