# kernels/: OpenCL C 1.2 sources, one file per op family; runtime/ embeds them at build time.
file(GLOB GCRAY_KERNEL_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cl)
list(SORT GCRAY_KERNEL_FILES)
set(GCRAY_KERNEL_FILES ${GCRAY_KERNEL_FILES} PARENT_SCOPE)
