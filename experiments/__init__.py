"""Experiments: what reproduces the thesis results on top of the co-simulation master, never imported by it.

``rabbit_scenarios`` generates the bundled RABBIT scenarios (R8, R9, R10) from the gait library;
``rabbit_plots`` draws the Appendix A figures from runs of them. See ``docs/architecture.md`` for where this
package sits among the others.
"""
