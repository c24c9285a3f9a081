"""Experiments: what reproduces the thesis results on top of the co-simulation master, never imported by it.

``rabbit_scenarios`` generates the bundled RABBIT scenarios (R8, R9, R10) from the gait library;
``rabbit_plots`` draws the Appendix A figures from runs of them; ``walking_plots`` draws the walking figures
(thesis Figs 3.4, 3.5, 3.14/3.15, footholds) and ``animation`` the 3D stick-figure GIF of any robot from results
folders, both read by ``run_folder``. See ``docs/architecture.md`` for where this
package sits among the others.
"""
