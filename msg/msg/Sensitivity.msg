# The derivative of the free unknowns by one design parameter at the held design,
# dx/db = -J_x^+ J_b (the minimum-norm one where the mechanism is mobile).
# The parameter, JOINT.FIELD.
string parameter
# The rows: the free unknowns (JOINT.FIELD[k]), the parameter itself left out.
string[] unknowns
# The number of columns: the parameter's components.
uint32 columns
# Row-major: len(unknowns) * columns values.
float64[] values
