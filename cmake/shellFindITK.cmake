# Finds ITK with the modules shell::io reads volumes through: MetaImage, NRRD, NIfTI and DICOM
# (GDCM). Used by the project and by its installed package config alike.
#
# ITK's DICOM module loads GDCM's package config, which on Debian reports every GDCM command-line
# tool it lists but does not ship (they are in libgdcm-tools) as a status message: some 40 lines
# per configure about files the DICOM reader never uses (it needs GDCM's libraries only). Status
# messages are therefore hidden while ITK is looked for; `cmake --log-level=STATUS` shows them.
block(SCOPE_FOR VARIABLES PROPAGATE ITK_FOUND ITK_LIBRARIES ITK_INCLUDE_DIRS)
    set(CMAKE_MESSAGE_LOG_LEVEL NOTICE)
    find_package(ITK QUIET COMPONENTS ITKCommon ITKIOImageBase ITKIOMeta ITKIONRRD ITKIONIFTI
                 ITKIOGDCM)
endblock()
