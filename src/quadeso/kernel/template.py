"""The composition header of the compiled loop: the only generated lines of a loop's file.

:mod:`quadeso.kernel.loop` is the loop; the copy that :mod:`quadeso.kernel.build` writes for
a composition is that file with the lines between its composition markers replaced by
:data:`HEADER`, filled with the composition's block modules and execution.
"""

BEGIN = "# BEGIN COMPOSITION"
END = "# END COMPOSITION"

HEADER = """# BEGIN COMPOSITION: {description}
import {plant} as P
import {actuation} as A
import {sensing} as SN
import {disturbance} as D
import {reference} as R
import {estimation} as E
import {control} as C
import {metrics} as M
import {source0} as S0
import {source1} as S1
import {error0} as SE0
import {error1} as SE1

SAMPLED = {sampled}
# END COMPOSITION"""
