# Pictures: PNG canvas and encoding (stb_image_write, compiled into Debian's libstb), plots, ray-cast
# renders of maps, top-down views of decisions.
surfront_add_layer(render
  SOURCES png_writer.cpp plot_writer.cpp map_render.cpp nbv_render.cpp
  LAYERS planner
  PRIVATE stb)
