# A target shape for a jamming membrane (membrane scene).
std_msgs/Header header
string shape_class              # flat | cylinder | dome | saddle
float64 curvature               # 1/m, largest |principal curvature| wanted; 0: use the nominal pressure
