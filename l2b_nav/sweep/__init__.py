"""``python -m l2b_nav sweep``: a policy x beta x seed x factor grid of training runs, evaluated.

``grid`` expands the grid and runs one grid point (train, then eval on the validation and test
streams) as plain subprocesses of the project's own verbs; ``cli`` spreads the points over Ray;
``bundle`` installs each beta's chosen run as a bundled model (``--bundle``, ``--bundle-sarl``).
Ray is imported only here (never by l2b_nav.sim, learn, eval or the ROS nodes).
"""
