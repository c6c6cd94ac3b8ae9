"""ffksm_lite: the helper package of ffksm-book.

A reproduction of "Teaching Robots to Build Simulations of Themselves" (Hu, Lin, Lipson). The
notebooks in ``notebooks/`` tell the story; everything they reuse lives here. Importing the
package has no side effects.

Each module's docstring names the chapter that explains it.
"""

__version__ = "0.1.0"
