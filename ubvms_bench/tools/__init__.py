"""The figure and report tools: each a module with ``main(argv)`` and an installed command
(``ubvms-track-figure``, ``ubvms-reach-figure``, ``ubvms-gait-report``, ``ubvms-heading-eval``,
``ubvms-update-readme``, ``ubvms-arm-reach``, ``ubvms-waypoint-shapes``, ``ubvms-make-figures``,
``ubvms-learning-report``, ``ubvms-snapshots``, ``ubvms-cross-cpu``)."""
