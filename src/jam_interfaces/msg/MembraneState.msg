# Predicted natural shape of a jamming membrane (Note S4).
std_msgs/Header header
string shape_class              # flat | cylinder | cap | saddle
float64 stretch                 # 1, layer stretch lambda
float64 principal_curvature_1   # 1/m
float64 principal_curvature_2   # 1/m
float64 gaussian_curvature      # 1/m^2
float64 mean_curvature          # 1/m
