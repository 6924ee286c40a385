# An object that was asked for and is not in the plan, and why.

int32 object_id                 # instance id in the scene; -1: it never entered the scene (an unusable mesh)
string name                     # model name, or the mesh path as given
string reason                   # e.g. "no legal placement", "time budget exhausted", "cannot read mesh: ..."
