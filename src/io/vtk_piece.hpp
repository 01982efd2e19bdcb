#pragma once
// A mesh series' piece as a VTK XML poly data file, in the VTK module
// (ghostflip_vtk.so; surface/factory.hpp says why a module): MeshWriter
// (mesh_writer.hpp) calls it, and writes the summaries and series itself.

class vtkPolyData;

/// Writes `mesh` to `path` (.vtp: appended raw binary, zlib-compressed) with
/// `pipeline` as a string field "pipeline"; a shallow copy, the mesh stays as
/// it is. Returns 1 on success, 0 when VTK could not write the file. Not
/// collective.
extern "C" int ghostflip_vtk_write_piece(vtkPolyData* mesh, const char* pipeline, const char* path);
